"""Choose a hardcore TD3 among a run's snapshots, by the rule in docs/models.md: every snapshot
(the actor and its Polyak average) runs `--episodes` episodes of BipedalWalkerHardcore-v3 from
a selection seed; the highest mean wins, then the fewest falls. Prints one CSV line per
snapshot and the choice. Not a test.

Usage: python tools/select_hardcore.py RUN/snapshots [--episodes 30] [--seed 2000000]
       [--from-step 0] [--steps N ...] [--only target] [--decide-every K] [--jobs 2]
       [--address HOST:PORT] > selection.csv

`--decide-every K` scores each snapshot deciding every K-th step rather than as its file says
(a snapshot: as it learned); tools/decide_every.py then writes the choice into the shipped file.

Snapshots are independent pieces: they run as Ray tasks (walker_ros.evaluation.fanout).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from walker_ros.deployment.policies import load_act
from walker_ros.evaluation import fanout
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.robot.action_repeat import decides_every

SNAPSHOT = re.compile(r"(?P<actor>actor|target)_(?P<step>\d+)\.pt")
FIELDS = ("step", "actor", "mean", "std", "fall_rate", "finish_rate", "decide_every")


def score(path: Path, episodes: int, seed: int, every: int = 0) -> dict:
    """One snapshot's CSV fields on the hardcore terrain (deciding every `every`-th step;
    0: as its file says)."""
    match = SNAPSHOT.fullmatch(path.name)
    act = load_act("td3", str(path))
    if every:
        act = decides_every(act, every)
    summary = evaluate(act, episodes, seed, hardcore=True).summary()
    fields = {"step": int(match["step"]), "actor": match["actor"], "decide_every": every}
    return fields | {k: round(summary[k], 3) for k in FIELDS[2:-1]}


def best(rows: list[dict]) -> dict:
    return max(rows, key=lambda r: (r["mean"], -r["fall_rate"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("snapshots", type=Path)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--seed", type=int, default=2_000_000)
    parser.add_argument("--from-step", type=int, default=0)
    parser.add_argument("--steps", type=int, nargs="+", help="score only these snapshots' steps")
    parser.add_argument(
        "--only", choices=("actor", "target"), help="score only the actors or their averages"
    )
    parser.add_argument("--decide-every", type=int, default=0, help="0: as each file says")
    fanout.add_arguments(parser, "snapshots")
    args = parser.parse_args(argv)
    paths = sorted(p for p in args.snapshots.glob("*.pt") if SNAPSHOT.fullmatch(p.name))
    paths = [p for p in paths if int(SNAPSHOT.fullmatch(p.name)["step"]) >= args.from_step]
    paths = [p for p in paths if args.only in (None, SNAPSHOT.fullmatch(p.name)["actor"])]
    if args.steps:
        paths = [p for p in paths if int(SNAPSHOT.fullmatch(p.name)["step"]) in args.steps]
    if not paths:
        print(f"error: no snapshots in {args.snapshots}", file=sys.stderr)
        return 2
    print(",".join(FIELDS), flush=True)

    def scored(_: int, row: dict) -> None:
        print(",".join(str(row[k]) for k in FIELDS), flush=True)

    pieces = [(p, args.episodes, args.seed, args.decide_every) for p in paths]
    try:
        with fanout.Fanout(args.jobs, args.address) as fan:
            rows = fan.map(score, pieces, scored, [p.name for p in paths], in_order=True)
    except fanout.FanoutError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    choice = best(rows)
    print(f"# chosen: {choice['actor']}_{choice['step']:07d}.pt", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
