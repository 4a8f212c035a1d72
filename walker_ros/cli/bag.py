"""Inspect, export, plot, render and repair walker bags (rosbag2 folders; no ROS graph needed)."""

from __future__ import annotations

import argparse
import sys

from walker_ros import bags

NAMESPACE_HELP = "namespace of the walker to read when the bag holds several (e.g. /w1)"


def add_mode_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--mode",
        choices=bags.MODES,
        default="lockstep",
        help="for a bag without effort_controller/applied, how the sim ran: lockstep (one step "
        "per command) or realtime (held commands)",
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    verbs = parser.add_subparsers(dest="bag_verb", required=True, metavar="VERB")

    info = verbs.add_parser(
        "info", help="what `ros2 bag info` prints, and whether every sim step is in the bag"
    )
    info.add_argument("path", metavar="PATH", help="bag folder")

    episodes = verbs.add_parser("episodes", help="one row per recorded episode, and a summary")
    episodes.add_argument("path", metavar="PATH", help="bag folder")
    episodes.add_argument("--namespace", default=None, help=NAMESPACE_HELP)

    export = verbs.add_parser(
        "export", help="transitions (obs, action, reward, next_obs, ...) into an .npz file"
    )
    export.add_argument("path", metavar="PATH", help="bag folder")
    export.add_argument("out", metavar="OUT", help="output file (.npz is added if missing)")
    export.add_argument("--namespace", default=None, help=NAMESPACE_HELP)
    add_mode_argument(export)
    export.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")

    plot = verbs.add_parser("plot", help="returns per episode and one episode's joint angles")
    plot.add_argument("path", metavar="PATH", help="bag folder")
    plot.add_argument("out", metavar="OUT.png", help="output image (.png is added if missing)")
    plot.add_argument("--namespace", default=None, help=NAMESPACE_HELP)
    plot.add_argument(
        "--episode", type=int, default=None, help="episode index to plot (default: the last)"
    )
    plot.add_argument("--overwrite", action="store_true", help="replace OUT.png if it exists")

    render = verbs.add_parser(
        "render",
        help="one episode replayed through the env's renderer into an animated GIF "
        "(GIF only: no video encoder is installed for mp4)",
        description="Replay an episode's recorded actions in a fresh env (every episode before "
        "it since the sim was seeded first) and draw it with the env's own renderer. Writes "
        "an animated GIF; there is no mp4, since no video encoder (ffmpeg, imageio, av) is "
        "installed. Fails if the replayed rewards differ from the recorded ones.",
    )
    render.add_argument("path", metavar="PATH", help="bag folder")
    render.add_argument(
        "out", metavar="OUT.gif", help="output animation (.gif is added if missing)"
    )
    render.add_argument(
        "--episode", type=int, default=0, metavar="N", help="episode index (default: 0)"
    )
    render.add_argument(
        "--every",
        type=int,
        default=2,
        metavar="K",
        help="a frame every K steps, each shown K/50 s (default: 2)",
    )
    render.add_argument(
        "--scale",
        type=float,
        default=0.5,
        metavar="S",
        help="frame size as a fraction of the env's 600x400 (default: 0.5)",
    )
    render.add_argument("--namespace", default=None, help=NAMESPACE_HELP)
    add_mode_argument(render)
    render.add_argument("--overwrite", action="store_true", help="replace OUT.gif if it exists")

    reindex = verbs.add_parser(
        "reindex", help="rebuild metadata.yaml of a bag whose recorder was killed"
    )
    reindex.add_argument("path", metavar="PATH", help="bag folder without metadata.yaml")


def main(args: argparse.Namespace) -> int:
    try:
        if args.bag_verb == "info":
            steps = bags.step_coverage(args.path)
            print(bags.format_info(bags.info(args.path), steps), end="")
        elif args.bag_verb == "episodes":
            print(bags.format_episodes(bags.episodes(args.path, args.namespace)), end="")
        elif args.bag_verb == "export":
            target, result = bags.export(
                args.path, args.out, args.namespace, args.mode, args.overwrite
            )
            skipped = (
                f" ({result.skipped} steps skipped: messages missing)" if result.skipped else ""
            )
            episodes = int(result.terminated.sum() + result.truncated.sum())
            print(f"{len(result)} transitions, {episodes} episode ends -> {target}{skipped}")
        elif args.bag_verb == "plot":
            target = bags.plot(args.path, args.out, args.episode, args.namespace, args.overwrite)
            print(f"plot -> {target}")
        elif args.bag_verb == "render":
            frames = bags.render_bag_episode(
                args.path,
                args.out,
                args.episode,
                args.every,
                args.scale,
                args.namespace,
                args.mode,
                args.overwrite,
            )
            target = bags.with_suffix(args.out, ".gif")
            print(f"episode {args.episode}: {frames} frames -> {target}")
        else:
            result = bags.reindex(args.path)
            print(f"reindexed {result.path}: {result.messages} messages")
    except bags.BagError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0
