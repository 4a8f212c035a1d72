"""`walker-ros robustness`: a policy against what real robots bring, row by row.

A fixed suite: nominal, each condition of `walker_ros.robot.perturbations` at two to four levels
(the middle one is the level the targets name; the next tier's, what a late and weak robot
brings, are marked too), and a combined row. Every row runs the same
episodes (`evaluate` from one seed), so rows and policies compare on equal terms. Rows are
independent pieces: they run as Ray tasks (`walker_ros.evaluation.fanout`), and each records
the node it ran on.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass

from tqdm import tqdm

from walker_ros.deployment.policies import POLICIES, load_act
from walker_ros.evaluation import fanout
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.robot.perturbations import Conditions, observation_noise


@dataclass(frozen=True)
class Row:
    condition: str
    level: str
    values: dict
    x: float = 0.0  # where the level sits on the plot's axis
    middle: bool = False  # the suite's middle level: the one the targets are set at
    next_tier: bool = False  # a level of the next tier of targets (--next-tier)


# Where nominal sits on each condition's axis, and its label (default: 0, "none").
NOMINAL_AT = {"motor strength": (1.0, "100%"), "control rate": (1.0, "50 Hz")}


SUITE = (
    Row("nominal", "-", {}),
    Row("sensor noise", "0.01", observation_noise(0.01), 0.01),
    Row("sensor noise", "0.02", observation_noise(0.02), 0.02, middle=True),
    Row("sensor noise", "0.05", observation_noise(0.05), 0.05, next_tier=True),
    Row("command delay", "20 ms", {"command_delay": 1}, 1, middle=True),
    Row("command delay", "40 ms", {"command_delay": 2}, 2),
    Row("command delay", "60 ms", {"command_delay": 3}, 3, next_tier=True),
    Row("effort noise", "4 N*m", {"effort_noise": 4.0}, 4),
    Row("effort noise", "8 N*m", {"effort_noise": 8.0}, 8, middle=True),
    Row("motor strength", "60%", {"motor_strength": 0.6}, 0.6),
    Row("motor strength", "65%", {"motor_strength": 0.65}, 0.65, next_tier=True),
    Row("motor strength", "80%", {"motor_strength": 0.8}, 0.8, middle=True),
    Row("motor strength", "120%", {"motor_strength": 1.2}, 1.2, middle=True),
    Row("control rate", "25 Hz", {"control_period": 2}, 2, middle=True),
    Row("control rate", "16.7 Hz", {"control_period": 3}, 3),
    Row("control rate", "12.5 Hz", {"control_period": 4}, 4, next_tier=True),
    Row("pushes", "5 N*s", {"push_impulse": 5.0}, 5),
    Row("pushes", "7.5 N*s", {"push_impulse": 7.5}, 7.5, middle=True),
    Row("pushes", "10 N*s", {"push_impulse": 10.0}, 10),
    Row("command drop", "10%", {"command_drop": 0.1}, 0.1),
    Row("command drop", "30%", {"command_drop": 0.3}, 0.3, middle=True),
    # Late answers as a loaded machine brings them over ROS (bench/realtime_under_load.py:
    # a third of the steps on a held command, up to 4 in a row): 20% of the commands late, by
    # up to 4 steps (80 ms).
    Row("late commands", "10%", {"command_late": 0.1}, 0.1),
    Row("late commands", "20%", {"command_late": 0.2}, 0.2, middle=True),
    Row(
        "combined",
        "20 ms + noise 0.02 + 90%",
        {"command_delay": 1, **observation_noise(0.02), "motor_strength": 0.9},
    ),
)


CONDITION_NAMES = tuple(dict.fromkeys(r.condition for r in SUITE))  # in suite order


def run_row(
    policy: str, model: str | None, row: Row, episodes: int, seed: int, hardcore: bool = False
) -> dict:
    """One row's summary (a fresh policy: its command history starts empty), on the normal
    or the hardcore terrain, and the node it ran on."""
    act = load_act(policy, model, seed)
    conditions = Conditions.parse(row.values)
    summary = evaluate(act, episodes, seed, hardcore, conditions=conditions).summary()
    row_fields = {
        "condition": row.condition,
        "level": row.level,
        "middle": row.middle,
        "next_tier": row.next_tier,
    }
    return {**row_fields, **summary, "node": fanout.this_node()}


def target_rows() -> tuple[Row, ...]:
    """Nominal, the middle levels and the combined row: what the targets are set on."""
    return tuple(r for r in SUITE if r.middle or r.condition in ("nominal", "combined"))


def next_tier_rows() -> tuple[Row, ...]:
    """Nominal, the next tier's levels and the combined row."""
    return tuple(r for r in SUITE if r.next_tier or r.condition in ("nominal", "combined"))


def run_suite(
    policy: str,
    model: str | None,
    episodes: int,
    seed: int,
    fan: fanout.Fanout | None = None,
    progress=None,
    rows: tuple[Row, ...] = SUITE,
    hardcore: bool = False,
) -> list[dict]:
    """Every row of `rows`, in order, on the normal or the hardcore terrain; the rows run on
    `fan` (default: one after the other here), `progress(row)` as each ends."""
    pieces = [(policy, model, r, episodes, seed, hardcore) for r in rows]
    names = [f"{policy} row {r.condition!r} {r.level}" for r in rows]
    done = None if progress is None else (lambda _, result: progress(result))
    return (fan or fanout.Fanout()).map(run_row, pieces, done, names)


def format_table(label: str, rows: list[dict]) -> str:
    lines = [
        f"{label}",
        f"{'condition':<16}{'level':<26}{'mean':>8}{'std':>8}{'falls':>7}{'finish':>8}",
    ]
    for r in rows:
        mark = "*" if r["middle"] else " "
        lines.append(
            f"{r['condition']:<16}{r['level'] + mark:<26}{r['mean']:>8.1f}{r['std']:>8.1f}"
            f"{r['fall_rate']:>7.0%}{r['finish_rate']:>8.0%}"
        )
    return "\n".join(lines)


def format_markdown(results: dict[str, list[dict]]) -> str:
    """One Markdown table: a row per condition and level, 'mean (fall rate)' per policy."""
    labels = list(results)
    lines = [
        "| condition | level | " + " | ".join(labels) + " |",
        "|---|---|" + "---|" * len(labels),
    ]
    for i, row in enumerate(next(iter(results.values()))):
        level = f"**{row['level']}**" if row["middle"] else row["level"]
        cells = [f"{results[k][i]['mean']:.1f} ({results[k][i]['fall_rate']:.0%})" for k in labels]
        lines.append(f"| {row['condition']} | {level} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(results: dict[str, list[dict]], path: str) -> None:
    """Return and fall rate against level, a panel per condition, a line per policy."""
    from matplotlib.figure import Figure  # the Agg canvas, no pyplot and no display

    measured = {row["condition"] for rows in results.values() for row in rows}
    conditions = [c for c in CONDITION_NAMES if c in measured and c not in ("nominal", "combined")]
    fig = Figure(figsize=(3.2 * len(conditions), 6), layout="constrained")
    axes = fig.subplots(2, len(conditions), squeeze=False)
    for j, condition in enumerate(conditions):
        at, label = NOMINAL_AT.get(condition, (0.0, "none"))
        points = sorted(
            [(at, label, ("nominal", "-"))]
            + [(r.x, r.level, (r.condition, r.level)) for r in SUITE if r.condition == condition]
        )
        for policy, rows in results.items():
            by_key = {(r["condition"], r["level"]): r for r in rows}
            drawn = [(x, by_key[key]) for x, _, key in points if key in by_key]
            xs = [x for x, _ in drawn]
            axes[0, j].plot(xs, [r["mean"] for _, r in drawn], marker="o", label=policy)
            axes[1, j].plot(xs, [r["fall_rate"] for _, r in drawn], marker="o")
        for ax in axes[:, j]:
            ax.set_xticks([x for x, _, _ in points], [name for _, name, _ in points])
        axes[0, j].set_title(condition)
        axes[0, j].axhline(300, color="gray", lw=0.5, ls="--")
        axes[1, j].set_ylim(-0.05, 1.05)
        axes[1, j].set_xlabel("level")
    axes[0, 0].set_ylabel("mean return")
    axes[1, 0].set_ylabel("fall rate")
    axes[0, 0].legend(fontsize="small")
    fig.savefig(path, dpi=90)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--policy",
        action="append",
        choices=POLICIES,
        required=True,
        help="learner to test (repeatable: one line per policy in the plot)",
    )
    parser.add_argument(
        "--model",
        action="append",
        default=[],
        help="model file or shipped name (e.g. robust) for each --policy, in order",
    )
    parser.add_argument("--episodes", type=int, default=100, help="episodes per row (100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every row's episodes (0)")
    fanout.add_arguments(parser, "rows")
    tier = parser.add_mutually_exclusive_group()
    tier.add_argument(
        "--targets", action="store_true", help="only nominal, the middle levels and combined"
    )
    tier.add_argument(
        "--next-tier",
        action="store_true",
        help="only nominal, the next tier's levels (60 ms, 12.5 Hz, 65%%, noise 0.05), combined",
    )
    parser.add_argument(
        "--condition",
        action="append",
        default=[],
        metavar="NAME",
        help='only the rows of this condition (repeatable; e.g. "pushes")',
    )
    parser.add_argument(
        "--hardcore", action="store_true", help="every row on BipedalWalkerHardcore-v3's terrain"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--markdown", action="store_true", help="print one Markdown table, a column per policy"
    )
    parser.add_argument("--plot", metavar="OUT.png", help="draw return and fall rate by level")


def main(args: argparse.Namespace) -> int:
    """Run the robustness suite: a table per policy (* marks the targets' middle levels)."""
    if args.episodes < 1 or args.jobs < 1:
        print("error: --episodes and --jobs must be at least 1", file=sys.stderr)
        return 2
    if args.model and len(args.model) != len(args.policy):
        print("error: give one --model per --policy, or none", file=sys.stderr)
        return 2
    models = args.model or [None] * len(args.policy)
    for policy, model in zip(args.policy, models):
        load_act(policy, model, args.seed)  # a bad model is one line before any work
    results: dict[str, list[dict]] = {}
    rows = target_rows() if args.targets else next_tier_rows() if args.next_tier else SUITE
    if args.condition:
        unknown = [c for c in args.condition if c not in CONDITION_NAMES]
        if unknown:
            known = list(CONDITION_NAMES)
            print(f"error: unknown condition {unknown[0]!r}; choose from {known}", file=sys.stderr)
            return 2
        rows = tuple(r for r in rows if r.condition in args.condition)
    total = len(rows) * args.episodes * len(args.policy)
    fan = fanout.Fanout(args.jobs, args.address)
    with fan, tqdm(total=total, unit="ep", file=sys.stderr, desc="robustness") as bar:
        for policy, model in zip(args.policy, models):
            label = policy if model is None else f"{policy} ({model})"

            def progress(row: dict) -> None:
                bar.set_postfix_str(f"{row['condition']} {row['level']}: {row['mean']:.0f}")
                bar.update(row["episodes"])

            results[label] = run_suite(
                policy, model, args.episodes, args.seed, fan, progress, rows, args.hardcore
            )
    if args.plot:
        plot(results, args.plot)
    if args.json:
        record = {"episodes": args.episodes, "seed": args.seed, "hardcore": args.hardcore}
        print(json.dumps({**record, "policies": results}))
    elif args.markdown:
        print(format_markdown(results))
    else:
        print("\n\n".join(format_table(label, table) for label, table in results.items()))
    return 0
