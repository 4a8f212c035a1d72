"""What Ray costs here: a local Ray's start and stop, and a small robustness suite run in this
process against the same suite as Ray tasks (`--jobs`), in one run. Not a test.

Usage: python bench/fanout_cost.py [--episodes 5] [--jobs 2] [--model robust] [--rows 11]
"""

from __future__ import annotations

import argparse
import os
import time

from walker_ros.evaluation import fanout
from walker_ros.evaluation.robustness import run_suite, target_rows
from walker_ros.learning.common.hardware import cpu_name


def timed_suite(fan: fanout.Fanout, model: str, episodes: int, rows: tuple) -> float:
    start = time.perf_counter()
    run_suite("td3", model, episodes, 0, fan, rows=rows)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes per row")
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--model", default="robust")
    parser.add_argument("--rows", type=int, default=None, help="the first N target rows (all)")
    args = parser.parse_args()
    rows = target_rows()[: args.rows]
    print(f"CPU: {cpu_name()}, {os.cpu_count()} cores; {len(rows)} rows x {args.episodes} episodes")

    serial = timed_suite(fanout.Fanout(1), args.model, args.episodes, rows)
    print(f"in this process: {serial:.1f} s")

    start = time.perf_counter()
    with fanout.Fanout(args.jobs) as fan:
        started = time.perf_counter() - start
        on_ray = timed_suite(fan, args.model, args.episodes, rows)
        stopping = time.perf_counter()
    stopped = time.perf_counter() - stopping
    print(f"local Ray, {args.jobs} CPUs: start {started:.1f} s, stop {stopped:.1f} s")
    print(f"as Ray tasks: {on_ray:.1f} s ({on_ray / serial:.2f}x in process)")
    whole = started + on_ray + stopped
    print(f"with start and stop: {whole:.1f} s ({whole / serial:.2f}x in process)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
