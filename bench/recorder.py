"""What recording costs the lockstep loop: sim + random policy in one process, without and with
the recorder, rounds interleaved in the same run. Prints steps/s and CPU time per step of both,
the ratio, and checks that the bag holds every message that was published. Not a test.

Usage: python bench/recorder.py [--seconds 5] [--rounds 3] [--storage mcap] [--process]
  --process: the recorder runs as its own `walker-ros recorder` process instead.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from walker_ros import bags, contract
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.recorder import RecorderNode
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import spin_for

DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "92"))  # the caller's, else one of its own
SENSORS = [contract.JOINT_STATES, contract.IMU, contract.TWIST, contract.SCAN, *contract.CONTACTS]


class Driver(PolicyNode):
    """The random policy; `stopped` ends the lockstep loop (no command, no step)."""

    stopped = False

    def on_observation(self, t, msgs):
        if not self.stopped:
            super().on_observation(t, msgs)


def spin_until(executor, done, timeout=30.0):
    deadline = time.perf_counter() + timeout
    while not done():
        if time.perf_counter() > deadline:
            raise SystemExit("timed out waiting for the nodes to connect")
        executor.spin_once(timeout_sec=0.05)


def loop(seconds: float, bag: Path | None, storage: str, process: bool) -> dict:
    """One measurement: steps/s and CPU us/step of this process, then the bag's check."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    executor = EventsExecutor(context=context)
    nodes, recorder, child = [], None, None

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    lockstep = [Parameter("mode", value="lockstep"), Parameter("resend_period", value=1000.0)]
    try:
        if bag is not None and process:
            walker_ros = str(Path(sys.executable).with_name("walker-ros"))
            ros_args = ["-p", f"output:={bag}", "-p", f"storage:={storage}", "--log-level", "warn"]
            child = subprocess.Popen(
                [walker_ros, "recorder", "--ros-args", *ros_args],
                env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)},
            )
        elif bag is not None:
            params = [Parameter("output", value=str(bag)), Parameter("storage", value=storage)]
            recorder = add(RecorderNode(context=context, parameter_overrides=params))
        if child is None:  # the policy first: it must see the sim's first observation
            driver = add(Driver("random_policy", policy_act("random"), context=context))
            sim = add(SimNode(context=context, parameter_overrides=lockstep))
        else:  # start once the recorder process has matched every topic
            sim = add(SimNode(context=context, parameter_overrides=lockstep))
            pubs = [sim.joint_pub, sim.reward_pub, sim.episode_pub, sim.clock_pub]
            spin_until(executor, lambda: all(p.get_subscription_count() for p in pubs))
            driver = add(Driver("random_policy", policy_act("random"), context=context))
            spin_until(executor, lambda: driver.commands.get_subscription_count() >= 2)
            sim.publish_sensors()  # the first observation again, now that all are listening
        spin_until(executor, lambda: driver.steps > 0)
        spin_for(executor, sim, 1.0)  # warm-up
        steps0, wall0, cpu0 = sim.physics_steps, time.perf_counter(), time.process_time()
        spin_for(executor, sim, seconds)
        steps = sim.physics_steps - steps0
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        driver.stopped = True
        last = -1
        while last != sim.physics_steps:  # commands in flight still step the sim
            last = sim.physics_steps
            spin_for(executor, sim, 0.3)
        if recorder is not None:
            recorder.close()
        if child is not None:
            spin_for(executor, sim, 1.0)  # the recorder process catches up
            child.terminate()
            child.wait(timeout=20)
        result = {"rate": steps / wall, "cpu_us": 1e6 * cpu / steps}
        if bag is not None:
            # With --process the first observation went out before the recorder matched, and
            # again after: the bag holds one of them, or both (count >= published then).
            published = {contract.CLOCK: sim.physics_steps}
            published.update({f"/{t}": sim.physics_steps for t in SENSORS})
            published[f"/{contract.REWARD}"] = sim.physics_steps - sim.episode_index - 1
            published[f"/{contract.EPISODE}"] = sim.episode_index
            published[f"/{contract.COMMANDS}"] = driver.steps
            info = bags.info(bag)
            result["missing"] = {t: n - info.count(t) for t, n in published.items()}
            result["messages"] = info.messages
        return result
    finally:
        if child is not None and child.poll() is None:
            child.kill()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="measuring time per case")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds per case")
    parser.add_argument("--storage", choices=tuple(bags.STORAGES), default="mcap", help="bag")
    parser.add_argument("--process", action="store_true", help="recorder in its own process")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="walker_ros_bench_"))
    without, with_recorder, missing, messages = [], [], {}, 0
    try:
        for n in range(args.rounds):
            without.append(loop(args.seconds, None, args.storage, args.process))
            run = loop(args.seconds, work / f"bag_{n}", args.storage, args.process)
            with_recorder.append(run)
            messages += run["messages"]
            for topic, count in run["missing"].items():
                missing[topic] = missing.get(topic, 0) + count
    finally:
        shutil.rmtree(work, ignore_errors=True)
    rate0 = statistics.median(r["rate"] for r in without)
    cpu0 = statistics.median(r["cpu_us"] for r in without)
    rate1 = statistics.median(r["rate"] for r in with_recorder)
    cpu1 = statistics.median(r["cpu_us"] for r in with_recorder)
    where = "own process" if args.process else "same process"
    print(f"median of {args.rounds} rounds of {args.seconds:.0f} s, {args.storage}")
    print(f"lockstep, 1 process        {rate0:7.0f} steps/s  {cpu0:6.0f} us CPU/step  1.00x")
    print(
        f"  + recorder ({where}) {rate1:7.0f} steps/s  {cpu1:6.0f} us CPU/step  "
        f"{rate1 / rate0:.2f}x steps/s, {cpu1 / cpu0:.2f}x CPU/step "
        f"(cost {100 * (1 - rate1 / rate0):.0f}% of the rate)"
    )
    # In one process the counts must match exactly; a separate recorder may hold one extra.
    lost = {t: n for t, n in missing.items() if n > 0 or (n < 0 and not args.process)}
    verdict = "none dropped" if not lost else f"MISMATCH (published - recorded): {lost}"
    print(f"messages in the bags: {messages}, {verdict}")


if __name__ == "__main__":
    main()
