"""What each training lever buys: env steps/s while learning for the classic and fast nets, in
fp32 and bf16, collected inline (one process) or by the worker process beside the learner,
all in one run. Each figure is the time of `train_td3` over `--steps` steps past
learning_starts minus the same run stopped at learning_starts (start-up and the random
phase cancel out). Not a test.

Usage: python bench/recipe_speed.py [--steps 3000] [--precisions fp32 bf16]
"""

from __future__ import annotations

import argparse
import tempfile
import time

from walker_ros.learning.collection import EnvSpec
from walker_ros.learning.hardware import cpu_name, native_bf16
from walker_ros.learning.recipes import RECIPES
from walker_ros.learning.td3 import TD3Config
from walker_ros.learning.training import TrainConfig, train_td3

LEARNING_STARTS = 2_000


def run_seconds(recipe: str, precision: str, in_worker: bool, total_steps: int) -> float:
    settings = RECIPES[recipe]
    agent_cfg = TD3Config(
        hidden=settings.hidden, batch_size=settings.batch_size, learning_starts=LEARNING_STARTS
    )
    with tempfile.TemporaryDirectory() as out:
        cfg = TrainConfig(
            total_steps=total_steps,
            out_dir=out,
            eval_interval=0,
            checkpoint_interval=10**9,
            precision=precision,
            collect_in_worker=in_worker,
        )
        start = time.perf_counter()
        train_td3(EnvSpec(), cfg, agent_cfg, log=lambda _: None)
        return time.perf_counter() - start


def steps_per_s(recipe: str, precision: str, in_worker: bool, steps: int) -> float:
    base = run_seconds(recipe, precision, in_worker, LEARNING_STARTS)
    full = run_seconds(recipe, precision, in_worker, LEARNING_STARTS + steps)
    return steps / (full - base)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3_000, help="timed steps past the start")
    parser.add_argument("--precisions", nargs="+", default=["fp32", "bf16"])
    args = parser.parse_args()
    print(f"CPU: {cpu_name()} (native bf16: {native_bf16()}); one torch thread")
    rows = []
    for recipe in ("classic", "fast"):
        for precision in args.precisions:
            # emulated bf16 is an order of magnitude slower: a tenth of the steps says as much
            steps = args.steps if precision == "fp32" or native_bf16() else args.steps // 10
            for in_worker in (False, True):
                rate = steps_per_s(recipe, precision, in_worker, steps)
                rows.append((recipe, precision, "worker" if in_worker else "inline", rate))
                print(f"  {rows[-1][:3]}: {rate:.1f} steps/s", flush=True)
    baseline = rows[0][3]
    print(f"\n{'recipe':<8} {'precision':<9} {'collection':<10} {'steps/s':>8} {'ratio':>6}")
    for recipe, precision, collection, rate in rows:
        print(f"{recipe:<8} {precision:<9} {collection:<10} {rate:>8.1f} {rate / baseline:>5.2f}x")


if __name__ == "__main__":
    main()
