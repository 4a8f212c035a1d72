"""Inspect, export, plot and repair walker bags (rosbag2 folders; no ROS graph needed)."""

from __future__ import annotations

import argparse
import sys

from walker_ros import bags

NAMESPACE_HELP = "namespace of the walker to read when the bag holds several (e.g. /w1)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    verbs = parser.add_subparsers(dest="bag_verb", required=True, metavar="VERB")

    info = verbs.add_parser("info", help="what `ros2 bag info` prints")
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
    export.add_argument(
        "--mode",
        choices=bags.MODES,
        default="lockstep",
        help="how the sim ran: lockstep (one step per command) or realtime (held commands)",
    )
    export.add_argument("--overwrite", action="store_true", help="replace OUT if it exists")

    plot = verbs.add_parser("plot", help="returns per episode and one episode's joint angles")
    plot.add_argument("path", metavar="PATH", help="bag folder")
    plot.add_argument("out", metavar="OUT.png", help="output image (.png is added if missing)")
    plot.add_argument("--namespace", default=None, help=NAMESPACE_HELP)
    plot.add_argument(
        "--episode", type=int, default=None, help="episode index to plot (default: the last)"
    )
    plot.add_argument("--overwrite", action="store_true", help="replace OUT.png if it exists")

    reindex = verbs.add_parser(
        "reindex", help="rebuild metadata.yaml of a bag whose recorder was killed"
    )
    reindex.add_argument("path", metavar="PATH", help="bag folder without metadata.yaml")


def main(args: argparse.Namespace) -> int:
    try:
        if args.bag_verb == "info":
            print(bags.format_info(bags.info(args.path)), end="")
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
        else:
            result = bags.reindex(args.path)
            print(f"reindexed {result.path}: {result.messages} messages")
    except bags.BagError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0
