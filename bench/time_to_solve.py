"""Time to a walking TD3: the trainer's default recipe trained from scratch on several seeds,
one after the other, each until a 100-episode check on unseen seeds gives >= 300, against
the baselines and the peers measured in the same run. Not a test.

For each seed it reports the wall time and env steps of the snapshot that passed the check
(the check runs beside the training, in the evaluator process) and their ratio to two
baselines, each its env steps/s measured here (bench/recipe_speed.py's measurement) times the
steps it needed: the classic recipe (td3.pt's, 340,000 steps) and the fast recipe with eager
updates and plain critics (the default recipe before its critics were layer-normalised:
170,000 steps, the median of its three seeds). A shared machine's speed drifts over minutes,
so each seed's ratio to the fast recipe is to that baseline's speed measured just before and
after the seed, where it ran. The peers, estimated the same way: Stable-Baselines3's TD3 and
SBX's (JAX) TD3 with the RL Zoo settings times the Zoo's ~743k steps to a rolling 300, and
SBX's SAC with the Zoo settings times the Zoo's 500k-step run (297.7 at its end: a lower
bound). Draws return against wall time.

The seeds are independent pieces: `--address` runs them as Ray tasks on a cluster, two CPUs
each (the learner and its collector), every seed's folder on the node that ran it. The default
`--jobs 1` trains them here one after the other, so that no seed's time shares the cores.

Usage: python bench/time_to_solve.py [--seeds 0 1 2] [--recipe fast] [--max-steps 600000]
           [--out runs/time_to_solve] [--plot docs/time_to_solve.png] [--json FILE]
           [--peer-steps 1500] [--peers "SB3 TD3" "SBX TD3" "SBX SAC"] [--eager] [--jobs 1]
           [--speed-steps 3000] [--speed-starts 2000] [--speed-warm 300]
           [--address HOST:PORT]
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from recipe_speed import LEARNING_STARTS, WARM, steps_per_s
from stable_baselines3.common.noise import NormalActionNoise
from td3_speed import stable_baselines3

from walker_ros.evaluation import fanout
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.common.hardware import choose_precision, cpu_name, precision_reason
from walker_ros.learning.td3.recipes import RECIPES
from walker_ros.learning.td3.td3 import TD3Config
from walker_ros.learning.td3.training import TrainConfig, train_td3

CLASSIC_STEPS_TO_SOLVE = 340_000  # td3.pt (docs/models.md)
FAST_EAGER_STEPS_TO_SOLVE = 170_000  # the fast recipe, eager: docs/time_to_solve, median seed
ZOO_STEPS_TO_300 = 743_000  # RL Zoo TD3, BipedalWalker-v3 (facts: rolling 100-episode mean)
ZOO_SAC_STEPS = 500_000  # RL Zoo SAC's run: 297.7 at its end, so at least this many to 300
PEERS = ("SB3 TD3", "SBX TD3", "SBX SAC")
GOAL, MOONSHOT = 0.5, 0.25  # of the fast recipe's eager time, median over the seeds


def read_evals(folder: Path) -> list[dict]:
    with (folder / "evals.csv").open() as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def sbx_steps_per_s(algorithm: str, steps: int, warmup: int) -> float:
    """Env steps/s of SBX's TD3 or SAC (JAX) with the RL Zoo's BipedalWalker-v3 settings,
    after `warmup` steps (random actions, then the jit compiles)."""
    import sbx

    from walker_ros.robot.walker_env import make_env

    common = {"buffer_size": 300_000, "batch_size": 256, "gamma": 0.98, "seed": 0}
    if algorithm == "TD3":
        noise = NormalActionNoise(np.zeros(4), 0.1 * np.ones(4))
        model = sbx.TD3(
            "MlpPolicy",
            make_env(),
            learning_rate=1e-3,
            learning_starts=warmup,
            action_noise=noise,
            policy_kwargs={"net_arch": [400, 300]},
            **common | {"buffer_size": 200_000},
        )
    else:
        model = sbx.SAC(
            "MlpPolicy",
            make_env(),
            learning_rate=7.3e-4,
            learning_starts=warmup,
            tau=0.02,
            train_freq=64,
            gradient_steps=64,
            policy_kwargs={"net_arch": [400, 300]},
            **common,
        )
    model.learn(total_timesteps=warmup + 64)  # the first updates: jit compiling
    start = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def fast_eager_steps_per_s(speed: tuple[int, int, int]) -> float:
    """The baseline's speed: the fast recipe with worker collection, eager updates and plain
    critics. `speed`: timed steps, random steps before them, untimed updates."""
    steps, learning_starts, warm = speed
    return steps_per_s(
        "fast", "fp32", True, steps, layer_norm=False, learning_starts=learning_starts, warm=warm
    )


def one_thread() -> None:
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)


def in_own_process(fn, *args):
    """fn(*args) in a new process with one torch thread, as this one has."""
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=spawn, initializer=one_thread) as pool:
        return pool.submit(fn, *args).result()


def train_seed(
    seed: int, recipe_name: str, max_steps: int, out: Path, compile: bool, speed: tuple
) -> dict:
    """One seed trained to solved, with the baseline's speed measured before and after it
    where it ran: a shared machine's speed drifts over minutes."""
    recipe = RECIPES[recipe_name]
    before = fast_eager_steps_per_s(speed)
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
        compile=compile,
    )
    agent_cfg = TD3Config(**recipe.td3_settings())
    start = time.perf_counter()
    train_td3(EnvSpec(), cfg, agent_cfg, log=lambda line: print(f"  seed {seed}: {line}"))
    result = {"seed": seed, "total_wall_s": round(time.perf_counter() - start, 1)}
    result["node"] = fanout.this_node()
    result["fast_eager_steps_per_s"] = [before, fast_eager_steps_per_s(speed)]
    result["fast_eager_solve_s"] = FAST_EAGER_STEPS_TO_SOLVE / np.mean(
        result["fast_eager_steps_per_s"]
    )
    solved = folder / "solved.json"
    result |= json.loads(solved.read_text()) if solved.exists() else {"step": None}
    result["evals"] = read_evals(folder)
    return result


def plot(results: list[dict], baseline_s: float, path: Path, cpu: str) -> None:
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
    ax.axvline(baseline_s / 60, color="red", lw=0.8, ls=":", label="fast recipe, eager (est.)")
    ax.set_xlabel("wall time (min)")
    ax.set_ylabel("evaluation return (10 episodes)")
    ax.set_title(
        "TD3 on BipedalWalker-v3: return against wall time (dot: 100-episode check)\n"
        f"on {cpu} ({os.cpu_count()} CPUs)"
    )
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
    parser.add_argument(
        "--peer-steps", type=int, default=1_500, help="timed steps of each peer; 0: skip them"
    )
    parser.add_argument(
        "--peers", nargs="+", default=list(PEERS), choices=PEERS, help="which peers to time (all)"
    )
    parser.add_argument("--eager", action="store_true", help="train without compile:=true")
    parser.add_argument("--speed-steps", type=int, default=3_000, help="timed baseline steps")
    parser.add_argument(
        "--speed-starts", type=int, default=LEARNING_STARTS, help="random steps before them"
    )
    parser.add_argument("--speed-warm", type=int, default=WARM, help="untimed updates before")
    fanout.add_arguments(parser, "seeds (two CPUs each)", jobs=1)
    args = parser.parse_args()
    one_thread()
    precision = choose_precision("auto")
    print(f"CPU: {cpu_name()}; precision {precision} ({precision_reason(precision)})")

    # the classic recipe as td3.pt trained: one process, one thread, fp32, 400-300, batch 100
    speed = (args.speed_steps, args.speed_starts, args.speed_warm)
    classic = steps_per_s(
        "classic", "fp32", False, args.speed_steps,
        learning_starts=args.speed_starts, warm=args.speed_warm,
    )  # fmt: skip
    classic_s = CLASSIC_STEPS_TO_SOLVE / classic
    print(f"classic recipe: {classic:.1f} env steps/s -> {classic_s / 60:.1f} min to solve")
    fast = fast_eager_steps_per_s(speed)
    baseline_s = FAST_EAGER_STEPS_TO_SOLVE / fast
    print(f"fast recipe, eager: {fast:.1f} env steps/s -> {baseline_s / 60:.1f} min to solve")
    peers = {}
    if args.peer_steps:
        # each in a process of its own, so that no library's runtime (JAX's threads, SB3's
        # torch settings) stays in the process that times the baseline and the seeds
        if "SB3 TD3" in args.peers:
            zoo = TD3Config(learning_starts=500)
            sb3 = in_own_process(stable_baselines3, args.peer_steps, 500, zoo)
            peers["SB3 TD3"] = (sb3, ZOO_STEPS_TO_300)
        for algorithm, steps in (("TD3", ZOO_STEPS_TO_300), ("SAC", ZOO_SAC_STEPS)):
            if f"SBX {algorithm}" in args.peers:
                rate = in_own_process(sbx_steps_per_s, algorithm, args.peer_steps, 500)
                peers[f"SBX {algorithm}"] = (rate, steps)
        for name, (rate, steps) in peers.items():
            print(f"{name} (Zoo): {rate:.1f} env steps/s -> {steps / rate / 60:.1f} min")

    updates = "eager" if args.eager else "compiled"
    print(f"seeds {args.seeds}: the {args.recipe} recipe, {updates} updates", flush=True)
    out = args.out.resolve()
    pieces = [
        (seed, args.recipe, args.max_steps, out, not args.eager, speed) for seed in args.seeds
    ]
    try:
        with fanout.Fanout(args.jobs, args.address, cpus_per_piece=2) as fan:
            results = fan.map(train_seed, pieces, names=[f"seed {s}" for s in args.seeds])
    except fanout.FanoutError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    print(f"\n{'seed':>4} {'steps':>8} {'wall min':>9} {'check min':>9} {'fast min':>9}", end="")
    print(f" {'to fast':>8} {'to classic':>10} {'check':>7}  node")
    ratios = []
    for r in results:
        if r["step"] is None:
            print(f"{r['seed']:>4} {'not solved in ' + str(args.max_steps):>34}")
            continue
        ratios.append(r["wall_s"] / r["fast_eager_solve_s"])  # the baseline beside the seed
        print(
            f"{r['seed']:>4} {r['step']:>8} {r['wall_s'] / 60:>9.1f} "
            f"{r['checked_wall_s'] / 60:>9.1f} {r['fast_eager_solve_s'] / 60:>9.1f} "
            f"{ratios[-1]:>7.2f}x {r['wall_s'] / classic_s:>9.2f}x {r['mean']:>7.1f}  {r['node']}"
        )
    print("(fast min: the fast recipe's eager time, its speed measured before and after the seed)")
    # a seed that did not solve counts as slower than any that did
    median = float(np.median(ratios + [np.inf] * (len(results) - len(ratios))))
    print(
        f"median time to solved: {median:.2f}x the fast recipe's eager time (goal {GOAL}x, "
        f"moonshot {MOONSHOT}x); {len(ratios)} of {len(results)} seeds solved"
    )
    for name, (rate, steps) in peers.items():
        print(f"{name} estimate: {steps / rate / baseline_s:.2f}x the fast recipe's eager time")
    if args.plot:
        plot(results, baseline_s, args.plot, cpu_name())
        print(f"plot: {args.plot}")
    if args.json:
        summary = {
            "cpu": cpu_name(),
            "precision": precision,
            "recipe": args.recipe,
            "classic_steps_per_s": classic,
            "classic_solve_s": classic_s,
            "fast_eager_steps_per_s": fast,
            "fast_eager_solve_s": baseline_s,
            "peers": {
                name: {"steps_per_s": rate, "steps": steps, "estimate_s": steps / rate}
                for name, (rate, steps) in peers.items()
            },
            "seeds": results,
            "median_ratio": median,
        }
        args.json.write_text(json.dumps(summary, indent=2))
    return 0 if median <= GOAL else 1


if __name__ == "__main__":
    sys.exit(main())
