"""Time to a walking TD3: the trainer's default recipe trained from scratch on several seeds,
one after the other, each until a 100-episode check on unseen seeds gives >= 300, against
today's baseline and Stable-Baselines3 measured in the same run. Not a test.

For each seed it reports the wall time and env steps of the snapshot that passed the check
(the check runs beside the training, in the evaluator process) and their ratio to the
baseline: the classic recipe's env steps/s (bench/recipe_speed.py's measurement, run here)
times the 340,000 steps td3.pt needed. The anchor is SB3's TD3 with the RL Zoo settings: its
env steps/s here times the Zoo's ~743k steps to a rolling 300. Draws return against wall
time for every seed.

Usage: python bench/time_to_solve.py [--seeds 0 1 2] [--recipe fast] [--max-steps 600000]
           [--out runs/time_to_solve] [--plot docs/time_to_solve.png] [--json FILE]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from recipe_speed import steps_per_s
from td3_speed import stable_baselines3

from walker_ros.learning.collection import EnvSpec
from walker_ros.learning.hardware import choose_precision, cpu_name, precision_reason
from walker_ros.learning.recipes import RECIPES
from walker_ros.learning.td3 import TD3Config
from walker_ros.learning.training import TrainConfig, train_td3

CLASSIC_STEPS_TO_SOLVE = 340_000  # td3.pt (docs/models.md)
ZOO_STEPS_TO_300 = 743_000  # RL Zoo TD3, BipedalWalker-v3 (facts: rolling 100-episode mean)
GOAL, MOONSHOT = 0.37, 0.2


def read_evals(folder: Path) -> list[dict]:
    with (folder / "evals.csv").open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def train_seed(seed: int, recipe_name: str, max_steps: int, out: Path) -> dict:
    recipe = RECIPES[recipe_name]
    folder = out / f"seed{seed}"
    cfg = TrainConfig(
        total_steps=max_steps,
        seed=seed,
        out_dir=str(folder),
        eval_interval=10_000,
        eval_episodes=10,
        checkpoint_interval=50_000,
        fall_reward=recipe.fall_reward,
        target_return=300.0,
    )
    agent_cfg = TD3Config(hidden=recipe.hidden, batch_size=recipe.batch_size)
    start = time.perf_counter()
    train_td3(EnvSpec(), cfg, agent_cfg, log=lambda line: print(f"  seed {seed}: {line}"))
    result = {"seed": seed, "total_wall_s": round(time.perf_counter() - start, 1)}
    solved = folder / "solved.json"
    result |= json.loads(solved.read_text()) if solved.exists() else {"step": None}
    result["evals"] = read_evals(folder)
    return result


def plot(results: list[dict], baseline_s: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for r in results:
        minutes = [e["wall_s"] / 60 for e in r["evals"]]
        (line,) = ax.plot(minutes, [e["mean"] for e in r["evals"]], label=f"seed {r['seed']}")
        if r["step"] is not None:
            ax.plot(r["wall_s"] / 60, r["mean"], "o", color=line.get_color())
    ax.axhline(300, color="grey", lw=0.8, ls="--")
    ax.axvline(GOAL * baseline_s / 60, color="green", lw=0.8, ls=":", label=f"goal {GOAL}x")
    ax.axvline(baseline_s / 60, color="red", lw=0.8, ls=":", label="classic recipe (est.)")
    ax.set_xlabel("wall time (min)")
    ax.set_ylabel("evaluation return (10 episodes)")
    ax.set_title("TD3 on BipedalWalker-v3: return against wall time (dot: 100-episode check)")
    ax.legend(loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--recipe", default="fast", choices=sorted(RECIPES))
    parser.add_argument("--max-steps", type=int, default=600_000, help="give up on a seed after")
    parser.add_argument("--out", type=Path, default=Path("runs/time_to_solve"))
    parser.add_argument("--plot", type=Path, default=None, help="PNG of return against time")
    parser.add_argument("--json", type=Path, default=None, help="write every figure here")
    parser.add_argument("--sb3-steps", type=int, default=1_500, help="timed SB3 steps; 0: skip")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)
    precision = choose_precision("auto")
    print(f"CPU: {cpu_name()}; precision {precision} ({precision_reason(precision)})")

    # the classic recipe as td3.pt trained: one process, one thread, fp32, 400-300, batch 100
    classic = steps_per_s("classic", "fp32", in_worker=False, steps=3_000)
    baseline_s = CLASSIC_STEPS_TO_SOLVE / classic
    print(f"classic recipe: {classic:.1f} env steps/s -> {baseline_s / 60:.1f} min to solve")
    sb3 = None
    if args.sb3_steps:
        sb3 = stable_baselines3(args.sb3_steps, 500, TD3Config(learning_starts=500))
        print(f"SB3 TD3 (Zoo): {sb3:.1f} env steps/s -> {ZOO_STEPS_TO_300 / sb3 / 60:.1f} min")

    results = []
    for seed in args.seeds:
        print(f"seed {seed}: training with the {args.recipe} recipe", flush=True)
        results.append(train_seed(seed, args.recipe, args.max_steps, args.out))

    print(f"\n{'seed':>4} {'steps':>8} {'wall min':>9} {'check min':>9} {'ratio':>6} {'check':>7}")
    ratios = []
    for r in results:
        if r["step"] is None:
            print(f"{r['seed']:>4} {'not solved in ' + str(args.max_steps):>34}")
            continue
        ratio = r["wall_s"] / baseline_s
        ratios.append(ratio)
        print(
            f"{r['seed']:>4} {r['step']:>8} {r['wall_s'] / 60:>9.1f} "
            f"{r['checked_wall_s'] / 60:>9.1f} {ratio:>6.2f} {r['mean']:>7.1f}"
        )
    met = sum(ratio <= GOAL for ratio in ratios)
    print(
        f"solved within {GOAL}x of the classic recipe's time: {met} of {len(results)} seeds "
        f"(goal: 2 of 3); within {MOONSHOT}x: {sum(ratio <= MOONSHOT for ratio in ratios)}"
    )
    if sb3:
        print(f"SB3 estimate: {ZOO_STEPS_TO_300 / sb3 / baseline_s:.2f}x the classic recipe")
    if args.plot:
        plot(results, baseline_s, args.plot)
        print(f"plot: {args.plot}")
    if args.json:
        summary = {
            "cpu": cpu_name(),
            "precision": precision,
            "recipe": args.recipe,
            "classic_steps_per_s": classic,
            "classic_solve_s": baseline_s,
            "sb3_steps_per_s": sb3,
            "sb3_estimate_s": ZOO_STEPS_TO_300 / sb3 if sb3 else None,
            "seeds": results,
            "median_ratio": float(np.median(ratios)) if ratios else None,
        }
        args.json.write_text(json.dumps(summary, indent=2))
    return 0 if met >= 2 else 1


if __name__ == "__main__":
    sys.exit(main())
