"""`walker-ros demo`: the sim and a policy node walking headless, one line per episode."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from walker_ros.deployment.models import SHIPPED, default_model, model_path
from walker_ros.deployment.policies import POLICIES, load_act
from walker_ros.evaluation.evaluate import evaluate_through_ros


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
        "--model",
        help="model file or shipped name (default: the policy's; td3 on --hardcore: hardcore)",
    )
    parser.add_argument(
        "--gif",
        default="demo.gif",
        metavar="PATH",
        help="write the first episode as an animated GIF here; '' for none (default: demo.gif)",
    )


def episodes(count: int) -> str:
    """'1 episode', '3 episodes'."""
    return f"{count} episode" if count == 1 else f"{count} episodes"


def chosen_model(args: argparse.Namespace) -> str | None:
    """The model the demo runs: the one asked for, else the shipped model for the terrain
    (td3 on hardcore: the hardcore model), else the policy's default (None)."""
    if args.model or not args.hardcore:
        return args.model
    return "hardcore" if "hardcore" in SHIPPED.get(args.policy, {}) else None


def main(args: argparse.Namespace) -> int:
    """The sim and a policy node in lockstep (see `evaluate_through_ros`), then the GIF."""
    model = chosen_model(args)
    act = load_act(args.policy, model, seed=args.seed)  # a ModelError: one line in cli
    actions: list[np.ndarray] = []  # what the policy answered, in order

    def recording(obs: np.ndarray) -> np.ndarray:
        action = np.clip(act(obs), -1.0, 1.0).astype(np.float32)
        actions.append(action)
        return action

    def on_episode(index: int, episode_return: float, outcome: str, steps: int) -> None:
        print(
            f"episode {index}: return {episode_return:8.2f}  ({outcome}, {steps} steps)", flush=True
        )

    terrain = "hardcore" if args.hardcore else "normal"
    running = f"{args.policy}_policy"
    if args.policy in SHIPPED or model:
        running += f" ({model_path(args.policy, model).name})"
    print(
        f"sim (lockstep, {terrain} terrain, seed {args.seed}) + {running}, "
        f"{episodes(args.episodes)}",
        flush=True,
    )
    try:
        result = evaluate_through_ros(
            recording, args.episodes, args.seed, args.hardcore, on_episode
        )
    except KeyboardInterrupt:
        return 0
    print(f"mean return over {episodes(len(result.returns))}: {np.mean(result.returns):.2f}")
    if args.gif:
        # The sim applies the first episode's answers but the last (it starts episode 1).
        return write_gif(args, result.steps[0], actions[: result.steps[0]])
    return 0


GIF_EVERY = 2  # physics steps per GIF frame: 25 frames/s, played in real time


def write_gif(args: argparse.Namespace, steps: int, actions: list) -> int:
    """The first episode as a GIF: its actions replayed through the env's renderer."""
    from walker_ros.robot import render  # pygame and Pillow only when a GIF is asked for

    try:
        frames = render.render_episode(actions, args.seed, args.hardcore, args.gif, every=GIF_EVERY)
    except OSError as err:
        print(f"error: cannot write {args.gif}: {err}")
        return 1
    if frames != render.frame_count(steps, GIF_EVERY):
        print("warning: the replay did not end where the ROS run did")
    print(f"gif of episode 0 ({steps} steps, {frames} frames): {Path(args.gif).resolve()}")
    return 0
