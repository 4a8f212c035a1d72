"""`walker-ros demo`: the sim and a policy node walking headless, one line per episode."""

from __future__ import annotations

import argparse
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from walker_ros import contract
from walker_ros.models import default_model
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import StartupError, keep_discovery_local
from walker_ros.policies import POLICIES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    default = "td3" if default_model("td3").exists() else "random"
    parser.add_argument(
        "--policy",
        choices=POLICIES,
        default=default,
        help=f"policy node to run (default: {default})",
    )
    parser.add_argument("--episodes", type=int, default=3, help="episodes to run (default: 3)")
    parser.add_argument("--seed", type=int, default=0, help="sim seed (default: 0)")
    parser.add_argument("--hardcore", action="store_true", help="BipedalWalkerHardcore-v3")
    parser.add_argument(
        "--gif",
        default="demo.gif",
        metavar="PATH",
        help="write the first episode as an animated GIF here; '' for none (default: demo.gif)",
    )


def main(args: argparse.Namespace) -> int:
    keep_discovery_local()
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = EventsExecutor(context=context)
    nodes = []
    try:
        policy = PolicyNode(f"{args.policy}_policy", policy_act(args.policy), context=context)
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
        recorded = []  # the first episode's actions, exactly as the sim converts the commands

        def on_command(msg: Float64MultiArray) -> None:
            if not summaries:
                recorded.append(contract.effort_to_action(msg.data)[0])

        if args.gif:
            policy.create_subscription(
                Float64MultiArray, contract.COMMANDS, on_command, contract.COMMAND_QOS
            )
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
        if args.gif and summaries:
            return write_gif(args, summaries[0], recorded)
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


GIF_EVERY = 2  # physics steps per GIF frame: 25 frames/s, played in real time


def write_gif(args: argparse.Namespace, first: contract.EpisodeSummary, actions: list) -> int:
    """Episode `first` as a GIF: the commands the sim applied, replayed through the renderer."""
    from walker_ros import render  # pygame and Pillow only when a GIF is asked for

    if len(actions) < first.steps:
        print(f"error: recorded {len(actions)} of the episode's {first.steps} commands, no GIF")
        return 1
    try:
        frames = render.render_episode(
            actions[: first.steps], first.seed, args.hardcore, args.gif, every=GIF_EVERY
        )
    except OSError as err:
        print(f"error: cannot write {args.gif}: {err}")
        return 1
    if frames != render.frame_count(first.steps, GIF_EVERY):
        print("warning: the replay did not end where the ROS run did")
    path = Path(args.gif).resolve()
    print(f"gif of episode {first.index} ({first.steps} steps, {frames} frames): {path}")
    return 0
