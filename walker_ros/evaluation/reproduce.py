"""`walker-ros reproduce`: the seed paper's experiments, rerun, beside the paper's tables.

Random control, Monte Carlo and Q-learning are rerun from scratch (sizes are flags; the
defaults are the paper's 1000 episodes); TD3 is the shipped nominal model (td3.pt, trained on
the plain env as the paper's) evaluated as the paper did (25 episodes), plus its training
run's record when given. The genetic algorithm, the DQN and TD3 with an LSTM, the paper's
future work, are their shipped models with the budgets they were trained in. Learning curves
go to PNGs like the paper's figures 5-8.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from walker_ros.cli.plot import PlotError, plot, read_run
from walker_ros.deployment.evolved import EvolvedPolicy
from walker_ros.deployment.models import model_path
from walker_ros.deployment.numpy_policies import training_record
from walker_ros.deployment.policies import load_act
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.learning.tabular.training import train_tabular
from walker_ros.robot.walker_env import make_env

# The learners the paper named as future work that walker_ros ships: row name, file record.
FUTURE_WORK = {
    "ga": ("Genetic algorithm (shipped ga.npz)", EvolvedPolicy.record),
    "dqn": ("DQN (shipped dqn.pt)", training_record),
    "lstm": ("TD3 with an LSTM (shipped lstm.pt)", training_record),
}

# Seed paper, tables 1-5 (mean and max return).
PAPER = {
    "random": (-102.9248, -0.3012, "1000 random episodes"),
    "mc": (-97.9856, -0.3238, "1000 episodes"),
    "qlearning": (-79.1221, 0.1280, "1000 episodes"),
    "td3": (130.91474, 277.41269438128, "25 episodes after 610 training episodes"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="runs/reproduce", help="folder for CSVs, models, PNGs")
    parser.add_argument(
        "--episodes",
        type=int,
        default=1000,
        help="random-control and tabular training episodes (paper: 1000)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=100,
        help="greedy episodes to evaluate each tabular learner (default: 100)",
    )
    parser.add_argument(
        "--td3-episodes",
        type=int,
        default=25,
        help="episodes to evaluate the shipped TD3 model (paper: 25)",
    )
    parser.add_argument(
        "--td3-run",
        type=Path,
        default=None,
        help="a TD3 training folder (episodes.csv, evals.csv) to plot",
    )
    parser.add_argument(
        "--future-episodes",
        type=int,
        default=100,
        help="episodes to evaluate each shipped model of the paper's future work: the genetic "
        "algorithm, the DQN, TD3 with an LSTM (default: 100)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of every experiment")


def _row(name: str, ours: str, paper_key: str) -> str:
    mean, best, what = PAPER[paper_key]
    return f"{name:<34} {mean:>9.2f} {best:>8.2f}   {ours}   (paper: {what})"


def main(args: argparse.Namespace) -> int:
    """Rerun the paper's experiments and print its tables beside ours."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}

    def progress(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    progress(f"random control: {args.episodes} episodes")
    results["random"] = evaluate(
        load_act("random", seed=args.seed), args.episodes, args.seed
    ).summary()
    for key, name in (("mc", "Monte Carlo"), ("qlearning", "Q-learning")):
        progress(f"{name}: training {args.episodes} episodes")
        model = train_tabular(key, make_env(), args.episodes, args.seed, out / key)
        progress(f"{name}: evaluating {args.eval_episodes} greedy episodes")
        results[key] = evaluate(load_act(key, model), args.eval_episodes, args.seed).summary()
        results[key]["training"] = _training_summary(out / key)
        _plot(out / key, out / f"{key}.png", f"{name}: training episodes")
    # The paper's TD3 learned on the plain env: so did the nominal model (td3.pt).
    progress(f"TD3: evaluating the shipped nominal model over {args.td3_episodes} episodes")
    results["td3"] = evaluate(load_act("td3", "nominal"), args.td3_episodes, args.seed).summary()
    if args.td3_run is not None:
        _plot(args.td3_run, out / "td3.png", "TD3: training episodes and evaluations")
    # The paper's future work ("Deep Q-Learning, LSTMs, and Genetic Algorithms"): the shipped
    # models and the budgets they were trained in.
    for key, (name, record_of) in FUTURE_WORK.items():
        progress(f"{name}: evaluating it over {args.future_episodes} episodes")
        results[key] = evaluate(load_act(key), args.future_episodes, args.seed).summary()
        results[key]["training"] = record_of(model_path(key))
    (out / "results.json").write_text(json.dumps(results, indent=2))

    print(f"{'experiment':<34} {'paper':>9} {'max':>8}   walker_ros mean, max (fall rate)")
    for key, name in (
        ("random", "Random control"),
        ("mc", "Monte Carlo (greedy)"),
        ("qlearning", "Q-learning (greedy)"),
        ("td3", "TD3 (shipped nominal)"),
    ):
        print(_row(name, _ours(results[key]), key))
    for key, (name, _) in FUTURE_WORK.items():
        budget = _budget(results[key]["training"])
        print(
            f"{name:<34} {'-':>9} {'-':>8}   {_ours(results[key])}   "
            f"(paper: future work; trained {budget})"
        )
    for key, name in (
        ("mc", "Monte Carlo (training episodes)"),
        ("qlearning", "Q-learning (training episodes)"),
    ):
        t = results[key]["training"]
        print(_row(name, f"{t['mean']:9.2f} {t['max']:8.2f} ({t['episodes']} ep)", key))
    print(f"results: {out / 'results.json'}; curves: {out}/*.png")
    return 0


def _ours(r: dict) -> str:
    return f"{r['mean']:9.2f} {r['max']:8.2f} ({r['fall_rate']:.0%}, {r['episodes']} ep)"


def _budget(record: dict) -> str:
    """A shipped model's training budget from its file's record."""
    if "stages" in record:
        return f"{record['stages']}; {record['wall_s'] / 60:.0f} min in all"
    steps = f"{record['env_steps'] if 'env_steps' in record else record['step']:,} env steps"
    if "generation" in record:
        steps = f"{record['generation'] + 1} generations, {steps}"
    return f"{steps}, {record['wall_s'] / 60:.0f} min"


def _training_summary(run: Path) -> dict:
    curves = read_run(run)
    return {
        "mean": float(curves.score.mean()),
        "max": float(curves.score.max()),
        "episodes": len(curves.score),
    }


def _plot(run: Path, png: Path, title: str) -> None:
    try:
        plot(read_run(run), png, title=title)
    except PlotError as err:
        print(f"warning: no plot for {run}: {err}", file=sys.stderr)
