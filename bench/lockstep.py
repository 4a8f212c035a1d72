"""Lockstep steps/s: sim + random policy in one process and in two, beside raw Gymnasium.

Prints each figure and its ratio to the raw env measured in this same run. Not a test.
Usage: python bench/lockstep.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.sim import SimNode
from walker_ros.walker_env import make_env

DOMAIN_ID = 91


def raw_gymnasium(seconds: float) -> float:
    env = make_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        steps += 1
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def spin_and_count(executor, policy: PolicyNode, seconds: float, warmup: float = 2.0) -> float:
    deadline = time.perf_counter() + warmup
    while time.perf_counter() < deadline or policy.steps == 0:
        executor.spin_once(timeout_sec=0.1)
    start_steps, start = policy.steps, time.perf_counter()
    while time.perf_counter() - start < seconds:
        executor.spin_once(timeout_sec=0.1)
    return (policy.steps - start_steps) / (time.perf_counter() - start)


def lockstep(seconds: float, two_processes: bool) -> float:
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    executor = EventsExecutor(context=context)
    policy = PolicyNode("random_policy", policy_act("random"), context=context)
    executor.add_node(policy)
    nodes, sim_process = [policy], None
    if two_processes:
        walker_ros = Path(sys.executable).with_name("walker-ros")
        sim_process = subprocess.Popen(
            [str(walker_ros), "sim", "--ros-args", "-p", "mode:=lockstep", "--log-level", "warn"],
            env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)},
        )
    else:
        nodes.append(
            SimNode(context=context, parameter_overrides=[Parameter("mode", value="lockstep")])
        )
        executor.add_node(nodes[-1])
    try:
        return spin_and_count(executor, policy, seconds, warmup=5.0 if two_processes else 1.0)
    finally:
        if sim_process is not None:
            sim_process.terminate()
            sim_process.wait(timeout=10)
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring time per case")
    args = parser.parse_args()
    raw = raw_gymnasium(args.seconds)
    print(f"raw gymnasium         {raw:8.0f} steps/s   1.00x")
    for label, two in (("lockstep, 1 process ", False), ("lockstep, 2 processes", True)):
        rate = lockstep(args.seconds, two)
        print(f"{label} {rate:8.0f} steps/s   {rate / raw:.2f}x")


if __name__ == "__main__":
    main()
