"""`walker-ros <verb>`: every `ros2 run walker_ros <exe>` executable, plus the tools."""

from __future__ import annotations

import argparse
import importlib
import sys

from walker_ros.errors import ModelError
from walker_ros.evaluation.fanout import FanoutError
from walker_ros.executables import EXECUTABLES, SUMMARIES
from walker_ros.nodes import entry

# Tool verbs: module with add_arguments(parser) and main(args) -> exit code.
TOOLS = {
    "demo": "walker_ros.cli.demo",
    "evaluate": "walker_ros.evaluation.evaluate",
    "export": "walker_ros.deployment.export",
    "robustness": "walker_ros.evaluation.robustness",
    "plot": "walker_ros.cli.plot",
    "bag": "walker_ros.cli.bag",
    "reproduce": "walker_ros.evaluation.reproduce",
    "tune": "walker_ros.learning.td3.tune",
}


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # the process itself, not a call from Python
        entry.use_own_ros_libraries()
        argv = sys.argv[1:]
    if argv and argv[0] in EXECUTABLES:
        # Node executables parse their own (ROS) arguments, exactly as under `ros2 run`, and
        # end the process as they do there.
        entry.run_executable(argv[0], [f"walker-ros {argv[0]}", *argv[1:]])
    parser = argparse.ArgumentParser(
        prog="walker-ros", description="BipedalWalker as a ROS 2 robot: nodes and tools."
    )
    verbs = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name in EXECUTABLES:
        verbs.add_parser(name, help=f"{SUMMARIES[name]} (node; --ros-args ... pass through)")
    tools = {}
    for name, module in TOOLS.items():
        tools[name] = importlib.import_module(module)
        doc = (tools[name].__doc__ or "").strip().splitlines()[0]
        tools[name].add_arguments(verbs.add_parser(name, help=doc, description=doc))
    args = parser.parse_args(argv)
    try:
        return tools[args.verb].main(args)
    except ModelError as err:  # a missing, corrupt or mismatched model or checkpoint file
        print(f"error: {err}", file=sys.stderr)
        return 2
    except FanoutError as err:  # no cluster at --address, or a piece (a Ray task) failed
        print(f"error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
