"""`walker-ros plot TRAIN_DIR OUT.png`: learning curves of a training run, from its CSV logs
(a genetic algorithm's run: fitness by generation, from generations.csv).

Draws what the seed paper's figures 5-8 show: the average score over the past 10 episodes
after every 10 episodes (figures 5, 6), every episode's score (figure 8), and the evaluation
mean with its min/max band (figure 7), against training episodes or environment steps. Reads
`episodes.csv` and `evals.csv` as the training loops write them (walker_ros.learning.common.logs);
a run still being written is fine (an incomplete last line is skipped).
"""

from __future__ import annotations

import argparse
import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SOLVED = 300.0  # the env's reward threshold
OUTCOME_COLOURS = {"fell": "tab:red", "finished": "tab:green", "time_limit": "tab:gray"}


class PlotError(Exception):
    """A user-caused problem: a missing folder or file, or a CSV without the needed columns."""


@dataclass
class Curves:
    """One run's logs as arrays (episodes.csv, evals.csv)."""

    episode: np.ndarray
    step: np.ndarray
    score: np.ndarray
    outcome: list[str]
    eval_episode: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_step: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_mean: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_min: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_max: np.ndarray = field(default_factory=lambda: np.zeros(0))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "train_dir", metavar="TRAIN_DIR", help="training run folder with episodes.csv, evals.csv"
    )
    parser.add_argument("out", metavar="OUT.png", help="image to write (PNG)")
    parser.add_argument(
        "--x",
        choices=("episodes", "steps"),
        default="episodes",
        help="horizontal axis: training episodes, as in the paper, or env steps "
        "(default: episodes)",
    )
    parser.add_argument(
        "--window",
        type=int,
        default=10,
        help="episodes averaged for the running score (default: 10, as in the paper)",
    )
    parser.add_argument(
        "--every",
        type=int,
        default=10,
        help="plot the running average after every this many episodes (default: 10)",
    )
    parser.add_argument(
        "--title", default=None, help="figure title (default: folder name, length, best evaluation)"
    )
    parser.add_argument("--dpi", type=int, default=100, help="image resolution (default: 100)")


def main(args: argparse.Namespace) -> int:
    try:
        if args.window < 1 or args.every < 1 or args.dpi < 1:
            raise PlotError("--window, --every and --dpi must be >= 1")
        train_dir = Path(args.train_dir)
        if (train_dir / "generations.csv").is_file():  # a neuroevolution run
            generations = plot_generations(train_dir, Path(args.out), args.title, args.dpi)
            print(f"wrote {args.out} ({generations} generations)")
            return 0
        curves = read_run(train_dir)
        title = args.title if args.title is not None else default_title(curves, train_dir.name)
        plot(curves, Path(args.out), args.x, args.window, args.every, title, args.dpi)
    except PlotError as err:
        print(f"error: {err}")
        return 2
    except ImportError as err:
        print(f"error: {err.name or 'matplotlib'} is not installed (see requirements-dev.txt)")
        return 2
    print(f"wrote {args.out} ({len(curves.episode)} episodes, {len(curves.eval_mean)} evaluations)")
    return 0


def read_run(train_dir: Path) -> Curves:
    """Both CSVs of a run; PlotError for a missing folder or file or missing columns."""
    if not train_dir.is_dir():
        raise PlotError(f"{train_dir} is not a folder")
    rows = _read_csv(train_dir / "episodes.csv", ("episode", "step", "return", "outcome"))
    if not rows:
        raise PlotError(f"{train_dir / 'episodes.csv'} has no episodes yet")
    evals = []  # tabular runs have no evaluations during training
    if (train_dir / "evals.csv").exists():
        evals = _read_csv(train_dir / "evals.csv", ("step", "episode", "mean", "min", "max"))
    repeat = _action_repeat(train_dir)  # the logs count decisions, each `repeat` env steps
    return Curves(
        episode=np.array([float(r["episode"]) for r in rows]),
        step=np.array([float(r["step"]) * repeat for r in rows]),
        score=np.array([float(r["return"]) for r in rows]),
        outcome=[r["outcome"] for r in rows],
        eval_episode=np.array([float(r["episode"]) for r in evals]),
        eval_step=np.array([float(r["step"]) * repeat for r in evals]),
        eval_mean=np.array([float(r["mean"]) for r in evals]),
        eval_min=np.array([float(r["min"]) for r in evals]),
        eval_max=np.array([float(r["max"]) for r in evals]),
    )


def _action_repeat(train_dir: Path) -> int:
    """The run's action repeat from its config.json (1 where it has none)."""
    try:
        config = json.loads((train_dir / "config.json").read_text())
        return int(config.get("td3", {}).get("action_repeat", 1))
    except (OSError, ValueError, AttributeError):
        return 1


def _read_csv(path: Path, needed: tuple[str, ...]) -> list[dict[str, str]]:
    if not path.is_file():
        raise PlotError(f"{path} not found")
    try:
        with path.open(newline="") as file:
            reader = csv.DictReader(file)
            missing = [name for name in needed if name not in (reader.fieldnames or ())]
            if missing:
                raise PlotError(f"{path} lacks column(s) {', '.join(missing)}")
            rows = []
            for row in reader:
                if None in row.values():
                    continue  # a short line: a live run has written only part of it
                try:
                    for name in needed:
                        if name != "outcome":
                            float(row[name])
                except ValueError:
                    continue
                rows.append(row)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise PlotError(f"cannot read {path}: {err}") from None
    return rows


def running_average(score: np.ndarray, window: int, every: int) -> tuple[np.ndarray, np.ndarray]:
    """(index of the last episode, mean score of the past `window` episodes) after every
    `every` episodes, as in the paper's figures 5 and 6."""
    ends = np.arange(every, len(score) + 1, every)
    means = np.array([score[max(0, end - window) : end].mean() for end in ends])
    return ends - 1, means


def plot(
    curves: Curves,
    out: Path,
    x: str = "episodes",
    window: int = 10,
    every: int = 10,
    title: str | None = None,
    dpi: int = 100,
) -> None:
    """Two panels: training scores (each episode and the running average), and evaluations."""
    from matplotlib.figure import Figure  # the Agg canvas, no pyplot and no display

    by_steps = x == "steps"
    xs = curves.step if by_steps else curves.episode
    xlabel = "environment steps" if by_steps else "training episodes"

    fig = Figure(figsize=(9, 7), dpi=dpi, layout="constrained")
    train, evals = fig.subplots(2, 1, sharex=True)
    if title:
        fig.suptitle(title)

    outcomes = np.array(curves.outcome)
    for outcome, colour in OUTCOME_COLOURS.items():
        mask = outcomes == outcome
        if mask.any():
            train.scatter(xs[mask], curves.score[mask], s=6, c=colour, alpha=0.5, label=outcome)
    other = ~np.isin(outcomes, list(OUTCOME_COLOURS))
    if other.any():
        train.scatter(xs[other], curves.score[other], s=6, c="tab:purple", alpha=0.5)
    ends, means = running_average(curves.score, window, every)
    if len(ends):
        train.plot(
            xs[ends], means, "-o", color="tab:blue", markersize=3, label=f"mean of past {window}"
        )
    if curves.score.max() >= SOLVED / 2:  # else the line would squash the curves
        train.axhline(
            SOLVED, color="black", linestyle=":", linewidth=1, label="solved (300)", zorder=0
        )
    train.set_ylabel("episode score")
    train.set_title(
        f"training: score of each episode, and the mean of the past {window} after every {every}"
    )
    train.legend(loc="upper left", fontsize="small", markerscale=2)
    train.grid(alpha=0.3)

    if len(curves.eval_mean):
        ex = curves.eval_step if by_steps else curves.eval_episode
        evals.fill_between(
            ex, curves.eval_min, curves.eval_max, color="tab:orange", alpha=0.25, label="min-max"
        )
        evals.plot(ex, curves.eval_mean, "-o", color="tab:orange", markersize=4, label="mean")
        evals.legend(loc="upper left", fontsize="small")
    else:
        evals.text(
            0.5, 0.5, "no evaluations yet", ha="center", va="center", transform=evals.transAxes
        )
    if len(curves.eval_max) and curves.eval_max.max() >= SOLVED / 2:
        evals.axhline(SOLVED, color="black", linestyle=":", linewidth=1)
    evals.set_ylabel("evaluation score")
    evals.set_title("deterministic evaluation episodes (fixed seeds)")
    evals.set_xlabel(xlabel)
    evals.grid(alpha=0.3)

    _save(fig, out)


def plot_generations(train_dir: Path, out: Path, title: str | None = None, dpi: int = 100) -> int:
    """A neuroevolution run's fitness by generation (best, median, mean) over its
    evaluations; returns the generations drawn."""
    from matplotlib.figure import Figure

    fields = ("generation", "env_steps", "best", "mean", "median")
    rows = _read_csv(train_dir / "generations.csv", fields)
    if not rows:
        raise PlotError(f"{train_dir / 'generations.csv'} has no generations yet")
    evals = []
    if (train_dir / "evals.csv").exists():
        evals = _read_csv(train_dir / "evals.csv", ("generation", "mean", "min", "max"))
    column = {name: np.array([float(r[name]) for r in rows]) for name in fields}
    fig = Figure(figsize=(9, 5), dpi=dpi, layout="constrained")
    axes = fig.subplots()
    generation = column["generation"]
    axes.plot(generation, column["best"], color="tab:green", label="best candidate")
    axes.plot(generation, column["median"], color="tab:blue", label="median candidate")
    axes.plot(generation, column["mean"], color="tab:gray", alpha=0.6, label="mean candidate")
    if evals:
        ex = np.array([float(r["generation"]) for r in evals])
        low, high = (np.array([float(r[k]) for r in evals]) for k in ("min", "max"))
        axes.fill_between(ex, low, high, color="tab:orange", alpha=0.2, label="evaluation min-max")
        axes.plot(ex, [float(r["mean"]) for r in evals], "-o", color="tab:orange", markersize=3,
                  label="evaluation mean (the network to ship)")  # fmt: skip
    axes.axhline(SOLVED, color="black", linestyle=":", linewidth=1, label="solved (300)")
    axes.set_xlabel("generation")
    axes.set_ylabel("return")
    steps = int(column["env_steps"][-1])
    fig.suptitle(title or f"{train_dir.name}: {len(rows)} generations, {steps:,} env steps")
    axes.legend(loc="lower right", fontsize="small")
    axes.grid(alpha=0.3)
    _save(fig, out)
    return len(rows)


def _save(fig, out: Path) -> None:
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, format="png")
    except OSError as err:
        raise PlotError(f"cannot write {out}: {err}") from None


def default_title(curves: Curves, name: str) -> str:
    """The run's name, its length and its best evaluation."""
    title = f"{name}: {len(curves.episode)} episodes, {int(curves.step[-1]):,} steps"
    if len(curves.eval_mean):
        title += f", best evaluation mean {curves.eval_mean.max():.1f}"
    return title
