"""`walker-ros demo`: the sim and a policy node walking headless, one line per episode."""

from __future__ import annotations

import argparse

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter

from walker_ros import contract
from walker_ros.models import default_model
from walker_ros.nodes.policy import PolicyNode, random_act, td3_act
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import StartupError, keep_discovery_local

POLICIES = {"td3": td3_act, "random": random_act}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    default = "td3" if default_model("td3").exists() else "random"
    parser.add_argument(
        "--policy",
        choices=sorted(POLICIES),
        default=default,
        help=f"policy node to run (default: {default})",
    )
    parser.add_argument("--episodes", type=int, default=3, help="episodes to run (default: 3)")
    parser.add_argument("--seed", type=int, default=0, help="sim seed (default: 0)")
    parser.add_argument("--hardcore", action="store_true", help="BipedalWalkerHardcore-v3")


def main(args: argparse.Namespace) -> int:
    keep_discovery_local()
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = EventsExecutor(context=context)
    nodes = []
    try:
        policy = PolicyNode(f"{args.policy}_policy", POLICIES[args.policy], context=context)
        nodes.append(policy)
        summaries: list[contract.EpisodeSummary] = []

        def on_episode(msg: DiagnosticArray) -> None:
            summary = contract.episode_summary(msg)
            summaries.append(summary)
            print(
                f"episode {summary.index}: return {summary.episode_return:8.2f}  "
                f"({summary.outcome}, {summary.steps} steps)",
                flush=True,
            )

        policy.create_subscription(DiagnosticArray, contract.EPISODE, on_episode, contract.STEP_QOS)
        params = [
            Parameter("mode", value="lockstep"),
            Parameter("seed", value=args.seed),
            Parameter("hardcore", value=args.hardcore),
        ]
        nodes.append(SimNode(context=context, parameter_overrides=params))
        for node in nodes:
            executor.add_node(node)
        print(
            f"sim (lockstep, seed {args.seed}) + {args.policy}_policy, {args.episodes} episodes",
            flush=True,
        )
        while len(summaries) < args.episodes and context.ok():
            executor.spin_once(timeout_sec=0.1)
        if summaries:
            mean = sum(s.episode_return for s in summaries) / len(summaries)
            print(f"mean return over {len(summaries)} episodes: {mean:.2f}")
    except StartupError as err:
        print(f"error: {err}")
        return 2
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()
    return 0
