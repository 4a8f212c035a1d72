"""What each training lever buys: env steps/s while learning for the classic and fast nets,
eager or compiled updates, in fp32 and bf16, collected inline (one process) or by the worker
process beside the learner, all in one run. Each figure is the time of `train_td3` over
`--steps` steps past a warm start minus the same run stopped at the warm start
(LEARNING_STARTS random steps, then WARM updates: start-up, the random phase and compiling
cancel out); compiling is timed on its own. Not a test.

Usage: python bench/recipe_speed.py [--steps 3000] [--precisions fp32 bf16] [--no-compile]
"""

from __future__ import annotations

import argparse
import tempfile
import time

from walker_ros.learning.collection import EnvSpec
from walker_ros.learning.hardware import cpp_compiler, cpu_name, native_bf16
from walker_ros.learning.recipes import RECIPES
from walker_ros.learning.td3 import TD3Config
from walker_ros.learning.training import TrainConfig, train_td3

LEARNING_STARTS = 2_000
WARM = 100  # updates before the timed steps: the compiled graphs are built by then


def run_seconds(
    recipe: str, precision: str, in_worker: bool, total_steps: int, compiled: bool = False
) -> float:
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
            compile="on" if compiled else "off",
            collect_in_worker=in_worker,
        )
        start = time.perf_counter()
        train_td3(EnvSpec(), cfg, agent_cfg, log=lambda _: None)
        return time.perf_counter() - start


def steps_per_s(
    recipe: str, precision: str, in_worker: bool, steps: int, compiled: bool = False
) -> float:
    warm = LEARNING_STARTS + WARM
    base = run_seconds(recipe, precision, in_worker, warm, compiled)
    full = run_seconds(recipe, precision, in_worker, warm + steps, compiled)
    return steps / (full - base)


def compile_seconds(recipe: str, precision: str) -> float:
    """The time compiling adds to a run (inline, WARM updates), as this process sees it:
    torch caches compiled graphs, on disk too, so a first run anywhere may take longer."""
    warm = LEARNING_STARTS + WARM
    return run_seconds(recipe, precision, False, warm, True) - run_seconds(
        recipe, precision, False, warm, False
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3_000, help="timed steps past the start")
    parser.add_argument("--precisions", nargs="+", default=["fp32", "bf16"])
    parser.add_argument("--no-compile", action="store_true", help="eager updates only")
    args = parser.parse_args()
    compiles = [False] if args.no_compile or cpp_compiler() is None else [False, True]
    print(f"CPU: {cpu_name()} (native bf16: {native_bf16()}); one torch thread")
    rows = []
    for recipe in ("classic", "fast"):
        for precision in args.precisions:
            # emulated bf16 is an order of magnitude slower: a tenth of the steps says as much
            steps = args.steps if precision == "fp32" or native_bf16() else args.steps // 10
            for compiled in compiles:
                for in_worker in (False, True):
                    rate = steps_per_s(recipe, precision, in_worker, steps, compiled)
                    updates = "compiled" if compiled else "eager"
                    rows.append((recipe, precision, updates, "worker" if in_worker else "inline"))
                    rows[-1] += (rate,)
                    print(f"  {rows[-1][:4]}: {rate:.1f} steps/s", flush=True)
    baseline = rows[0][4]
    print(
        f"\n{'recipe':<8} {'precision':<9} {'updates':<9} {'collection':<10} {'steps/s':>8}", end=""
    )
    print(f" {'ratio':>6}")
    for recipe, precision, updates, collection, rate in rows:
        print(f"{recipe:<8} {precision:<9} {updates:<9} {collection:<10} {rate:>8.1f}", end="")
        print(f" {rate / baseline:>5.2f}x")
    if True in compiles:
        for recipe in ("classic", "fast"):
            print(f"compiling ({recipe}, fp32): {compile_seconds(recipe, 'fp32'):.1f} s")


if __name__ == "__main__":
    main()
