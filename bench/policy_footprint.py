"""Policy footprint: each policy executable started beside a fresh realtime sim, its default
model, its resident memory (VmRSS) once it commands the walker, how long it takes from its
process start to its "ready" line and to its first command (the sim holds its first
observation until then, sent again every second), and its answer: from the observation it
answered first (the last one before its first command, as this process heard it) to that
command. The sim's own RSS is the baseline row: what any ROS node with the walker's physics
costs here. Not a test.

Usage: python bench/policy_footprint.py [--policies td3 lstm ...] [--settle 3]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

sys.path.insert(0, str(Path(__file__).parent))
from soak import rss_mib

from walker_ros import contract
from walker_ros.executables import EXECUTABLES
from walker_ros.learning.common.hardware import cpu_name

DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "93"))  # the caller's, else one of its own
WALKER_ROS = str(Path(sys.executable).with_name("walker-ros"))
POLICIES = [name.removesuffix("_policy") for name in EXECUTABLES if name.endswith("_policy")]


class Node:
    """A `walker-ros NAME` process whose output is read on a thread: when a line came."""

    def __init__(self, name: str, args: list[str]):
        env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)}
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [WALKER_ROS, name, "--ros-args", *args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.lines: list[tuple[float, str]] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for text in self.proc.stdout:
            self.lines.append((time.monotonic(), text.rstrip()))

    def wait_for(self, words: str, timeout: float) -> float:
        """Seconds from the process start to the first line holding `words`."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for at, text in list(self.lines):
                if words in text:
                    return at - self.started
            if self.proc.poll() is not None:
                break
            time.sleep(0.01)
        output = "\n".join(text for _, text in self.lines[-20:])
        raise SystemExit(f"no line with {words!r} in {timeout:g} s:\n{output}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def measure(
    policy: str, commands: list[float], observations: list[float], settle: float, timeout: float
) -> dict:
    """One policy beside a fresh sim: start times (s) and both processes' RSS (MiB)."""
    sim = Node("sim", ["-p", "real_time_factor:=1.0"])
    try:
        sim.wait_for("sim ready", timeout)
        observations.clear()
        deadline = time.monotonic() + timeout
        while not observations:  # heard: this process and the sim discovered each other
            if time.monotonic() > deadline:
                raise SystemExit(f"heard no observation from the sim in {timeout:g} s")
            time.sleep(0.01)
        commands.clear()
        node = Node(f"{policy}_policy", [])
        try:
            ready = node.wait_for(f"{policy}_policy ready", timeout)
            deadline = time.monotonic() + timeout
            while not commands and time.monotonic() < deadline:
                if node.proc.poll() is not None:
                    raise SystemExit(f"{policy}_policy exited with {node.proc.returncode}")
                time.sleep(0.005)
            if not commands:
                raise SystemExit(f"{policy}_policy sent no command in {timeout:g} s")
            first = commands[0] - node.started
            answered = max(t for t in observations if t <= commands[0])
            time.sleep(settle)  # commanding the walker all the while
            return {
                "ready": ready,
                "first": first,
                "answer_ms": 1000 * (commands[0] - answered),
                "rss": rss_mib(node.proc.pid),
                "sim": rss_mib(sim.proc.pid),
            }
        finally:
            node.stop()
    finally:
        sim.stop()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policies", nargs="+", choices=POLICIES, default=POLICIES)
    parser.add_argument("--settle", type=float, default=3.0, help="s commanding before RSS")
    parser.add_argument("--timeout", type=float, default=60.0, help="s to wait for a node")
    args = parser.parse_args()
    os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    rclpy.init()
    listener = rclpy.create_node("policy_footprint")
    commands: list[float] = []
    observations: list[float] = []
    listener.create_subscription(
        JointState,
        contract.JOINT_STATES,
        lambda _: observations.append(time.monotonic()),
        contract.STEP_QOS,
        raw=True,
    )
    listener.create_subscription(
        Float64MultiArray,
        contract.COMMANDS,
        lambda _: commands.append(time.monotonic()),
        contract.COMMAND_QOS,
        raw=True,
    )
    spinning = threading.Thread(target=rclpy.spin, args=(listener,), daemon=True)
    spinning.start()
    print(f"{cpu_name()}, {os.cpu_count()} cores, a fresh realtime sim per policy")
    rows, sims = [], []
    try:
        for policy in args.policies:
            result = measure(policy, commands, observations, args.settle, args.timeout)
            rows.append((f"{policy}_policy", result))
            sims.append(result["sim"])
            print(
                f"  {policy}_policy: RSS {result['rss']:.0f} MiB, ready {result['ready']:.2f} s, "
                f"first command {result['first']:.2f} s, "
                f"{result['answer_ms']:.1f} ms after the observation it answered",
                flush=True,
            )
    finally:
        rclpy.try_shutdown()
        spinning.join(timeout=5)
    header = f"{'process':>18}  {'RSS MiB':>8}  {'ready s':>8}  {'first command s':>16}"
    print(f"{header}  {'answer ms':>10}")
    print(f"{'sim (baseline)':>18}  {max(sims):8.0f}")
    for name, r in rows:
        line = f"{name:>18}  {r['rss']:8.0f}  {r['ready']:8.2f}  {r['first']:16.2f}"
        print(f"{line}  {r['answer_ms']:10.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
