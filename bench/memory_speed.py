"""What memory costs the learner: TD3 updates/s with the fast recipe's nets (128-128,
layer-normalised critics, batch 100) without memory and with an LSTM over the last 6 and 12
steps (`algorithm:=lstm`, `lstm.memory`), eager and compiled, in one run on one torch thread.
Each figure is the timed updates past WARM (compiled: the graphs are built by then) over the
time they took; the buffer holds random rows (an update's cost does not depend on them). With
`action_repeat:=k` an update comes once per decision, so the learner's cost per env step is
1/k of these. Not a test.

Usage: python bench/memory_speed.py [--updates 300] [--memories 0 6 12] [--no-compile]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from walker_ros.learning.common.hardware import cpp_compiler, cpu_name
from walker_ros.learning.td3.recipes import RECIPES
from walker_ros.learning.td3.td3 import TD3, TD3Config
from walker_ros.robot.memory import Memory

WARM = 20
ROWS = 5_000


def updates_per_s(memory: int, updates: int, compiled: bool) -> float:
    """Updates/s of a fresh learner with a window of `memory` steps (0: plain TD3)."""
    dim = Memory.input_dim(memory, 24)
    settings = RECIPES["fast"].td3_settings()
    agent = TD3(dim, 4, TD3Config(**settings, memory=memory, buffer_size=ROWS), seed=0)
    rng = np.random.default_rng(0)
    agent.buffer.add_many(
        rng.normal(size=(ROWS, dim)),
        rng.uniform(-1.0, 1.0, (ROWS, 4)),
        rng.normal(size=ROWS),
        rng.normal(size=(ROWS, dim)),
        np.zeros(ROWS),
    )
    if compiled:
        agent.compile()
    for _ in range(WARM):
        agent.update()
    start = time.perf_counter()
    for _ in range(updates):
        agent.update()
    return updates / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=300, help="timed updates per figure")
    parser.add_argument("--memories", type=int, nargs="+", default=[0, 6, 12])
    parser.add_argument("--no-compile", action="store_true", help="eager updates only")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    modes = ["eager"] + ([] if args.no_compile or not cpp_compiler() else ["compiled"])
    print(f"CPU: {cpu_name()}; fast nets, batch 100, {args.updates} updates per figure")
    baseline = None
    for mode in modes:
        for memory in args.memories:
            rate = updates_per_s(memory, args.updates, mode == "compiled")
            baseline = baseline or rate
            name = f"LSTM over {memory} steps" if memory else "no memory"
            label = f"{name}, {mode}"
            print(f"{label:<30} {rate:8.1f} updates/s  {rate / baseline:5.2f}x")
    print("ratios: to the first row (no memory, eager)")


if __name__ == "__main__":
    main()
