"""Falls over ROS when the policy's answers come late: `sim` (realtime, x4) and a policy node
(`td3_policy` unless --policy says another) in their own processes while busy processes
compete for the cores, once per model, in the same run. Prints each model's fall rate and
mean return over the episodes beside the same episodes in lockstep in process (the baseline:
same terrains, every answer on time), how often the sim stepped with no new command (the
episode message's late_steps) and how long those runs of held steps were (late_runs), and the
same runs in process under the suite's late-command rows, to compare. Not a test.

Usage: python bench/realtime_under_load.py [--busy 8] [--episodes 20] [--models nominal robust]
       [--policy td3] [--hardcore] [--suite-steps 20000]
(--models default: the policy node's own default model.)
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from walker_ros import contract
from walker_ros.deployment.policies import load_act
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.evaluation.robustness import SUITE
from walker_ros.learning.common.hardware import cpu_name
from walker_ros.robot.perturbations import Conditions, PerturbedWalker

DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "93"))  # the caller's, else one of its own
WALKER_ROS = str(Path(sys.executable).with_name("walker-ros"))


def busy_processes(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def run_model(
    policy: str, model: str, episodes: int, seed: int, rate: float, hardcore: bool
) -> list:
    """Episodes of sim + POLICY_policy (model) in two processes, as their episode messages say."""
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)}
    log = ["--log-level", "warn"]
    sim_args = ["-p", f"real_time_factor:={rate}", "-p", f"seed:={seed}", *log]
    sim_args += ["-p", f"hardcore:={str(hardcore).lower()}"]
    policy_args = [*([] if model == "default" else ["-p", f"model:={model}"]), *log]
    children = [
        subprocess.Popen([WALKER_ROS, "sim", "--ros-args", *sim_args], env=env),
        subprocess.Popen([WALKER_ROS, f"{policy}_policy", "--ros-args", *policy_args], env=env),
    ]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    node = Node("bench_listener", context=context)
    summaries = []
    node.create_subscription(
        DiagnosticArray,
        contract.EPISODE,
        lambda m: summaries.append(contract.episode_summary(m)),
        contract.STEP_QOS,
    )
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + episodes * 2000 / (50 * rate) * 3 + 60
    try:
        while len(summaries) < episodes and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        for child in children:
            child.send_signal(signal.SIGINT)
        for child in children:
            child.wait(timeout=30)
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    return summaries[:episodes]


def held_share(runs: Counter, steps: int) -> str:
    held = sum(length * count for length, count in runs.items())
    return (
        f"no new command for {held / max(steps, 1):.1%} of steps, at most {max(runs, default=0)} "
        f"in a row; runs (length:count) {contract.format_counts(dict(runs))}"
    )


def in_process_runs(values: dict, steps: int) -> Counter:
    """Runs of physics steps with no newly applied command in a PerturbedWalker under `values`,
    sent a fresh command every step (lockstep, as the suite runs)."""
    walker = PerturbedWalker(Conditions.parse(values))
    walker.reset(seed=0)
    runs, run = Counter(), 0
    for _ in range(steps):
        before = walker.held
        walker.receive(np.zeros(4, np.float32))  # a new object: `held is before` means held
        step = walker.physics_step()
        held = walker.held is before
        if held:
            run += 1
        if run and (not held or step.done):  # a run ends with a new command or the episode
            runs[run], run = runs[run] + 1, 0
        if step.done:
            walker.reset()
    if run:
        runs[run] += 1
    walker.close()
    return runs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--busy", type=int, default=8, help="busy processes beside (8)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per model (20)")
    parser.add_argument("--models", nargs="+", default=["nominal", "robust"])
    parser.add_argument("--policy", default="td3", choices=["td3", "lstm", "dqn", "ga"])
    parser.add_argument("--rate", type=float, default=4.0, help="real_time_factor (4)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hardcore", action="store_true", help="BipedalWalkerHardcore-v3")
    parser.add_argument(
        "--suite-steps", type=int, default=20_000, help="steps of each in-process row (20,000)"
    )
    args = parser.parse_args()
    terrain = "hardcore" if args.hardcore else "normal"
    print(
        f"{cpu_name()}, {os.cpu_count()} cores, {args.busy} busy processes, "
        f"real_time_factor {args.rate}, {terrain} terrain, {args.policy}_policy"
    )
    load = busy_processes(args.busy)
    try:
        for model in args.models:
            episodes = run_model(
                args.policy, model, args.episodes, args.seed, args.rate, args.hardcore
            )
            falls = sum(e.outcome == "fell" for e in episodes)
            n = max(len(episodes), 1)
            mean = sum(e.episode_return for e in episodes) / n
            runs = sum((Counter(e.late_runs) for e in episodes), Counter())
            steps = sum(e.steps for e in episodes)
            act = load_act(args.policy, None if model == "default" else model)
            lockstep = evaluate(act, n, args.seed, args.hardcore)
            print(
                f"{model:>8}: {falls} of {len(episodes)} episodes fell, mean return {mean:.1f} "
                f"(lockstep in process: {lockstep.outcomes.count('fell')} fell, mean "
                f"{np.mean(lockstep.returns):.1f}); {held_share(runs, steps)}",
                flush=True,
            )
    finally:
        for p in load:
            p.kill()
    print(f"in process, the suite's rows ({args.suite_steps:,} steps each):")
    for row in SUITE:
        if "command_late" in row.values:
            runs = in_process_runs(row.values, args.suite_steps)
            print(f"  {row.condition} {row.level}: {held_share(runs, args.suite_steps)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
