"""Soak: `sim` (realtime, x4) + `td3_policy` + `recorder`, each in its own process, for a long
run. Prints every process's memory (RSS) over time and its growth, then checks the bag: every
published step present (bag info's step coverage), every episode's summary there. Not a test.

Usage: python bench/soak.py [--minutes 30] [--rate 4] [--out /tmp/soak]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from walker_ros import bags
from walker_ros.learning.common.hardware import cpu_name

DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "94"))  # the caller's, else one of its own
WALKER_ROS = str(Path(sys.executable).with_name("walker-ros"))


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--rate", type=float, default=4.0, help="real_time_factor (4)")
    parser.add_argument("--out", default="/tmp/walker_ros_soak", help="bag folder (replaced)")
    args = parser.parse_args()
    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)}
    quiet = ["--log-level", "warn"]
    names = ("recorder", "sim", "td3_policy")
    arguments = {
        "recorder": ["-p", f"output:={out}"],
        "sim": ["-p", f"real_time_factor:={args.rate}"],
        "td3_policy": [],
    }
    procs = {}
    for name in names:  # the recorder first; the sim holds still until the first command
        procs[name] = subprocess.Popen(
            [WALKER_ROS, name, "--ros-args", *arguments[name], *quiet], env=env
        )
        time.sleep(3.0)  # start-up order only; nothing is measured against it
    print(f"{cpu_name()}, {os.cpu_count()} cores, {args.minutes:g} min, x{args.rate:g}")
    samples = {name: [] for name in names}
    start = time.monotonic()
    try:
        while time.monotonic() - start < args.minutes * 60:
            time.sleep(min(30.0, args.minutes * 60 / 20))
            for name, proc in procs.items():
                if proc.poll() is not None:
                    raise SystemExit(f"{name} exited early with {proc.returncode}")
                samples[name].append(rss_mib(proc.pid))
            line = ", ".join(f"{n} {s[-1]:.0f} MiB" for n, s in samples.items())
            print(f"{(time.monotonic() - start) / 60:5.1f} min: {line}", flush=True)
    finally:
        for name in ("td3_policy", "sim", "recorder"):
            procs[name].send_signal(signal.SIGINT)
            procs[name].wait(timeout=30)
    for name, values in samples.items():
        # growth from the first sample after warm-up (a tenth of the run) to the last
        base = values[max(1, len(values) // 10)] if len(values) > 2 else values[0]
        print(
            f"{name:>10}: RSS {values[0]:.0f} -> {values[-1]:.0f} MiB, "
            f"growth after warm-up {100 * (values[-1] - base) / base:+.1f}%"
        )
    (coverage,) = bags.step_coverage(out)
    report = bags.episodes(out)
    # Each episode is its reset step plus its summary's steps; what is left is the unfinished one.
    unsummarised = coverage.last - (report.steps + len(report.rows))
    print(
        f"bag: steps 1-{coverage.last}, {'complete' if coverage.complete else coverage.missing}; "
        f"{len(report.rows)} episode summaries ({dict(report.outcomes)}), "
        f"mean return {report.returns.mean():.1f}; steps after the last summary: "
        f"{unsummarised} (the episode still running at the stop, <= 1601)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
