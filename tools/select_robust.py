"""Choose a robust TD3 among a run's snapshots, by the rule in docs/models.md: every snapshot
runs the suite's target rows (nominal, the middle levels, combined) for a few episodes on a
selection seed; the lowest mean fall rate over the middle levels wins, then the highest worst
middle-level mean. With `--next-tier` it runs the next tier's rows instead: the graded rows
are the tier's levels and the combined row, and the highest worst mean wins, then the lowest
mean fall rate (the tier's goal is >= 250 and <= 10% falls on every row; its models seldom
fall, and walk slowest on weak motors). Prints one CSV line per snapshot and the
choice. Not a test.

Usage: python tools/select_robust.py RUN/snapshots [--episodes 10] [--seed 2000000]
       [--from-step 0] [--next-tier] [--jobs 2] [--address HOST:PORT] > selection.csv

Every snapshot's rows are independent pieces: they run as Ray tasks
(walker_ros.evaluation.fanout), all snapshots at once.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from walker_ros.evaluation import fanout
from walker_ros.evaluation.robustness import next_tier_rows, run_row, target_rows

FIELDS = ("step", "actor", "nominal", "middle_mean", "middle_min", "middle_fall_rate", "combined")
TIER_FIELDS = tuple(f.replace("middle", "tier") for f in FIELDS)
SNAPSHOT = re.compile(r"(?P<actor>actor|target)_(?P<step>\d+)\.pt")


def graded(row: dict, next_tier: bool) -> bool:
    """Whether a row counts in the rule: a middle level, or the next tier's levels and
    combined."""
    if next_tier:
        return row["next_tier"] or row["condition"] == "combined"
    return row["middle"]


def summarize(path: Path, rows: list[dict], next_tier: bool = False) -> dict:
    """The CSV fields (FIELDS' names) of the snapshot at `path` from its rows' results."""
    middle = [r for r in rows if graded(r, next_tier)]
    by_condition = {r["condition"]: r for r in rows}
    match = SNAPSHOT.fullmatch(path.name)
    return {
        "step": int(match["step"]),
        "actor": match["actor"],
        "nominal": round(by_condition["nominal"]["mean"], 1),
        "middle_mean": round(sum(r["mean"] for r in middle) / len(middle), 1),
        "middle_min": round(min(r["mean"] for r in middle), 1),
        "middle_fall_rate": round(sum(r["fall_rate"] for r in middle) / len(middle), 3),
        "combined": round(by_condition["combined"]["mean"], 1),
    }


def choose(scores: list[dict], next_tier: bool = False) -> dict:
    """The rule: the lowest mean middle-level fall rate, then the highest worst middle mean.
    For the next tier the other way round: its falls are rare, its slowest row binds."""
    if next_tier:
        return max(scores, key=lambda s: (s["middle_min"], -s["middle_fall_rate"]))
    return min(scores, key=lambda s: (s["middle_fall_rate"], -s["middle_min"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("snapshots", type=Path, help="folder of actor_N.pt / target_N.pt")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=2_000_000)
    parser.add_argument("--from-step", type=int, default=0, help="skip earlier snapshots")
    parser.add_argument("--next-tier", action="store_true", help="the next tier's rows")
    fanout.add_arguments(parser, "rows")
    args = parser.parse_args(argv)
    paths = sorted(
        p
        for p in args.snapshots.iterdir()
        if (m := SNAPSHOT.fullmatch(p.name)) and int(m["step"]) >= args.from_step
    )
    if not paths:
        print(f"error: no actor_N.pt or target_N.pt in {args.snapshots}", file=sys.stderr)
        return 2
    print(",".join(TIER_FIELDS if args.next_tier else FIELDS), flush=True)
    rows = next_tier_rows() if args.next_tier else target_rows()
    pieces = [("td3", str(p), r, args.episodes, args.seed) for p in paths for r in rows]
    names = [f"{p.name} row {r.condition!r} {r.level}" for p in paths for r in rows]
    results: list[dict] = []
    scores = []

    def scored(_: int, result: dict) -> None:
        results.append(result)
        if len(results) % len(rows) == 0:  # a snapshot's last row: its line
            path = paths[len(scores)]
            scores.append(summarize(path, results[-len(rows) :], args.next_tier))
            print(",".join(str(scores[-1][f]) for f in FIELDS), flush=True)

    try:
        with fanout.Fanout(args.jobs, args.address) as fan:
            fan.map(run_row, pieces, scored, names, in_order=True)
    except fanout.FanoutError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    best = choose(scores, args.next_tier)
    print(f"# chosen: {best['actor']} at step {best['step']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
