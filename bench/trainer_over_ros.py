"""How a trainer's env steps/s scale with the lockstep sims it learns from over ROS: 1, 2 and
4 sim processes (namespaces /w1.., as on several hosts) into one `trainer source:=ros`, on this
machine's loopback. Not a test.

For each number of sims, three trainer runs, each timed from start to exit: A collects
`--start` steps and stops; B collects `--start + --steps` with no updates (collection alone);
C learns from step `--start` on, one update per transition (eager: too short to compile).
Collection steps/s = steps / (B - A), learning steps/s = steps / (C - A): start-up, discovery
and the first steps cancel out.

Usage: python bench/trainer_over_ros.py [--sims 1 2 4] [--steps 4000] [--start 1000]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from walker_ros.learning.common.hardware import cpu_name

WALKER_ROS = Path(sys.executable).with_name("walker-ros")
DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "92"))  # the caller's, else one of its own


def walker_ros(*args: str) -> list[str]:
    return [str(WALKER_ROS), *args]


def trainer_seconds(namespaces: list[str], total: int, learning_starts: int) -> float:
    """Wall seconds of one trainer run from its start to its exit."""
    with tempfile.TemporaryDirectory() as out:
        params = [
            "source:=ros",
            f"namespaces:=[{','.join(namespaces)}]",
            f"total_steps:={total}",
            f"learning_starts:={learning_starts}",
            f"output:={out}",
            "eval_interval:=0",
            "checkpoint_interval:=100000000",
        ]
        args = walker_ros("trainer", "--ros-args", *[a for p in params for a in ("-p", p)])
        start = time.perf_counter()
        subprocess.run(
            [*args, "--log-level", "warn"], env=env(), check=True, stdout=subprocess.DEVNULL
        )
        return time.perf_counter() - start


def env() -> dict:
    return {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)}


def measure(sims: int, steps: int, start: int) -> tuple[float, float]:
    """(collection, learning) env steps/s of one trainer learning from `sims` sims."""
    namespaces = [f"/w{i}" for i in range(1, sims + 1)]
    processes = [
        subprocess.Popen(
            walker_ros(
                *("sim", "--ros-args", "-r", f"__ns:={ns}", "-p", "mode:=lockstep"),
                *("-p", "publish_clock:=false", "--log-level", "warn"),
            ),
            env=env(),
        )
        for ns in namespaces
    ]
    try:
        base = trainer_seconds(namespaces, start, start)
        collecting = trainer_seconds(namespaces, start + steps, start + steps)
        learning = trainer_seconds(namespaces, start + steps, start)
    finally:
        for process in processes:
            process.send_signal(signal.SIGINT)
        for process in processes:
            process.wait(timeout=30)
    return steps / (collecting - base), steps / (learning - base)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sims", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--steps", type=int, default=4_000, help="timed env steps per run")
    parser.add_argument("--start", type=int, default=1_000, help="untimed first steps")
    args = parser.parse_args()
    print(f"CPU: {cpu_name()}, {os.cpu_count()} cores; sims in lockstep on loopback")
    rows = [(sims, *measure(sims, args.steps, args.start)) for sims in args.sims]
    base = rows[0]
    print(f"\n{'sims':>4} {'collection steps/s':>19} {'ratio':>6}", end="")
    print(f" {'learning steps/s':>17} {'ratio':>6}")
    for sims, collection, learning in rows:
        print(
            f"{sims:>4} {collection:>19.1f} {collection / base[1]:>5.2f}x "
            f"{learning:>17.1f} {learning / base[2]:>5.2f}x"
        )


if __name__ == "__main__":
    main()
