"""What each training lever buys: env steps/s while learning for the classic and fast nets,
eager or compiled updates, in fp32 and bf16, collected inline (one process) or by the worker
process beside the learner, all in one run. Each figure comes from one `train_td3` run: its
updates (one per env step) past a warm start (LEARNING_STARTS random steps, then WARM
updates, so the compiled graphs are built) over the time they took. Compiling is timed on its
own. Not a test.

Usage: python bench/recipe_speed.py [--steps 3000] [--recipes classic fast]
           [--precisions fp32 bf16] [--no-compile] [--learning-starts 2000] [--warm 300]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch

from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.common.hardware import cpp_compiler, cpu_name, native_bf16
from walker_ros.learning.td3.recipes import RECIPES
from walker_ros.learning.td3.td3 import TD3, TD3Config
from walker_ros.learning.td3.training import TrainConfig, train_td3

LEARNING_STARTS = 2_000
WARM = 300  # updates before the timed steps: the compiled graphs are built by then


def agent_config(
    recipe: str, learning_starts: int = LEARNING_STARTS, layer_norm: bool | None = None
) -> TD3Config:
    """The recipe's TD3 settings; `layer_norm` other than None overrides the recipe's."""
    settings = RECIPES[recipe].td3_settings()
    if layer_norm is not None:
        settings["layer_norm"] = layer_norm
    return TD3Config(**settings, learning_starts=learning_starts)


def steps_per_s(
    recipe: str,
    precision: str,
    in_worker: bool,
    steps: int,
    compiled: bool = False,
    layer_norm: bool | None = None,
    learning_starts: int = LEARNING_STARTS,
    warm: int = WARM,
) -> float:
    """Env steps/s of one run while it learns: its updates (one per env step) past the first
    `warm`, timed as they finish (the bench wraps TD3.update to take the time)."""
    stamps: list[float] = []
    update = TD3.update

    def timed_update(agent: TD3) -> dict:
        losses = update(agent)
        stamps.append(time.perf_counter())
        return losses

    with tempfile.TemporaryDirectory() as out:
        cfg = TrainConfig(
            total_steps=learning_starts + warm + steps,
            out_dir=out,
            eval_interval=0,
            checkpoint_interval=10**9,
            precision=precision,
            compile=compiled,
            collect_in_worker=in_worker,
        )
        TD3.update = timed_update
        try:
            agent_cfg = agent_config(recipe, learning_starts, layer_norm)
            train_td3(EnvSpec(), cfg, agent_cfg, log=lambda _: None)
        finally:
            TD3.update = update
    timed = stamps[warm:]
    return (len(timed) - 1) / (timed[-1] - timed[0])


def compile_seconds(recipe: str) -> float:
    """What the first compiled updates (both graphs) take over eager ones, in this process:
    torch caches compiled graphs, on disk too, so a first run anywhere may take longer."""
    agent = TD3(24, 4, agent_config(recipe, 0))
    rng = np.random.default_rng(0)
    n = 1_000
    agent.buffer.add_many(
        rng.normal(size=(n, 24)), rng.uniform(-1, 1, (n, 4)), rng.normal(size=n),
        rng.normal(size=(n, 24)), np.zeros(n, dtype=bool),
    )  # fmt: skip
    start = time.perf_counter()
    for _ in range(2):
        agent.update()
    eager = time.perf_counter() - start
    agent.compile()
    start = time.perf_counter()
    for _ in range(2):
        agent.update()
    seconds = time.perf_counter() - start - eager
    torch.compiler.reset()
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3_000, help="timed steps past the start")
    parser.add_argument("--recipes", nargs="+", default=["classic", "fast"], choices=RECIPES)
    parser.add_argument("--precisions", nargs="+", default=["fp32", "bf16"])
    parser.add_argument("--no-compile", action="store_true", help="eager updates only")
    parser.add_argument("--learning-starts", type=int, default=LEARNING_STARTS, help="random steps")
    parser.add_argument("--warm", type=int, default=WARM, help="updates before the timed ones")
    args = parser.parse_args()
    compiles = [False] if args.no_compile or cpp_compiler() is None else [False, True]
    print(f"CPU: {cpu_name()} (native bf16: {native_bf16()}); one torch thread")
    rows = []
    for recipe in args.recipes:
        # a recipe with layer-normalised critics is timed without them too (fp32): their cost
        variants = [(None, precision) for precision in args.precisions]
        if RECIPES[recipe].layer_norm and "fp32" in args.precisions:
            variants.insert(0, (False, "fp32"))
        for layer_norm, precision in variants:
            name = recipe if layer_norm is None else f"{recipe}-noLN"
            # emulated bf16 is an order of magnitude slower: a tenth of the steps says as much
            steps = args.steps if precision == "fp32" or native_bf16() else args.steps // 10
            for compiled in compiles:
                for in_worker in (False, True):
                    rate = steps_per_s(
                        recipe, precision, in_worker, steps, compiled, layer_norm,
                        args.learning_starts, args.warm,
                    )  # fmt: skip
                    updates = "compiled" if compiled else "eager"
                    rows.append((name, precision, updates, "worker" if in_worker else "inline"))
                    rows[-1] += (rate,)
                    print(f"  {rows[-1][:4]}: {rate:.1f} steps/s", flush=True)
    baseline = rows[0][4]
    print(
        f"\n{'recipe':<10} {'precision':<9} {'updates':<9} {'collection':<10} {'steps/s':>8}",
        end="",
    )
    print(f" {'ratio':>6}")
    for recipe, precision, updates, collection, rate in rows:
        print(f"{recipe:<10} {precision:<9} {updates:<9} {collection:<10} {rate:>8.1f}", end="")
        print(f" {rate / baseline:>5.2f}x")
    print("(RECIPE-noLN: the recipe without its layer-normalised critics)")
    if True in compiles:
        for recipe in args.recipes:
            print(f"compiling ({recipe}, fp32): {compile_seconds(recipe):.1f} s")


if __name__ == "__main__":
    main()
