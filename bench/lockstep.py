"""Lockstep steps/s: sim + random policy in one process and in two, beside raw Gymnasium.

Prints each figure and its ratio to the raw env measured in this same run, and the ceiling
of one process: the contract's messages alone (the sim's 10 publishes and the policy's 6
takes and its command, as raw bytes, in one process) with no physics and no Python work.
Not a test. Usage: python bench/lockstep.py [--seconds 10]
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
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from tf2_msgs.msg import TFMessage

from walker_ros import cdr, contract
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import spin_for
from walker_ros.robot.walker_env import WalkerSim, make_env

DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "91"))  # the caller's, else one of its own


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


def messages_only(seconds: float) -> float:
    """Loops/s of the lockstep message pattern with nothing else: the transport's floor."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    sim, policy = (rclpy.create_node(name, context=context) for name in ("sim", "policy"))
    encoder, state = cdr.StepEncoder(), WalkerSim().reset(seed=0).state
    frames = encoder.encode(state, contract.stamp(1))
    payloads = [
        cdr.AppliedEncoder().encode([0.0] * contract.ACT_DIM, contract.stamp(1)),
        cdr.clock(contract.stamp(1)),
        frames.joint_states,
        frames.imu,
        frames.twist,
        frames.scan,
        *frames.contacts,
        cdr.TfEncoder().encode(state, contract.stamp(1)),
        cdr.float64(0.0),
    ]
    qos = contract.STEP_QOS
    sensor_types = [msg_type for _, msg_type, _ in contract.SENSOR_TOPICS]
    types = [JointState, Clock, *sensor_types, TFMessage, Float64]
    pubs = [sim.create_publisher(t, f"bench/t{i}", qos) for i, t in enumerate(types)]
    command = policy.create_publisher(Float64MultiArray, "bench/cmd", contract.COMMAND_QOS)
    command_bytes = cdr.float64_array([0.0] * 4)
    loops, taken = [0], [0]

    def on_command(_: bytes) -> None:
        loops[0] += 1
        for pub, payload in zip(pubs, payloads):
            pub.publish(payload)

    def on_sensor(_: bytes) -> None:
        taken[0] += 1
        if taken[0] == len(sensor_types):
            taken[0] = 0
            command.publish(command_bytes)

    sim.create_subscription(Float64MultiArray, "bench/cmd", on_command, qos, raw=True)
    for i, msg_type in enumerate(sensor_types, start=2):
        policy.create_subscription(msg_type, f"bench/t{i}", on_sensor, qos, raw=True)
    executor = EventsExecutor(context=context)
    for node in (sim, policy):
        executor.add_node(node)
    try:
        while command.get_subscription_count() == 0 or pubs[2].get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.1)
        on_command(b"")
        start_loops, start = loops[0], time.perf_counter()
        spin_for(executor, sim, seconds)
        return (loops[0] - start_loops) / (time.perf_counter() - start)
    finally:
        executor.shutdown()
        for node in (sim, policy):
            node.destroy_node()
        context.try_shutdown()


def spin_and_count(executor, policy: PolicyNode, seconds: float, warmup: float = 2.0) -> float:
    spin_for(executor, policy, warmup)
    while policy.steps == 0:
        spin_for(executor, policy, 0.5)
    start_steps, start = policy.steps, time.perf_counter()
    spin_for(executor, policy, seconds)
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
    floor_s = 1 / messages_only(args.seconds)
    ceiling = 1 / (floor_s + 1 / raw)
    print(f"messages only         {1 / floor_s:8.0f} loops/s   ({1e6 * floor_s:.0f} us a step)")
    print(
        f"1-process ceiling     {ceiling:8.0f} steps/s   {ceiling / raw:.2f}x (physics + messages)"
    )


if __name__ == "__main__":
    main()
