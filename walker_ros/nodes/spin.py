"""How every walker_ros executable runs a node: local discovery, a fast executor, clean exit."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node


class StartupError(Exception):
    """A user error found while starting a node (bad parameter, bad model file)."""


def keep_discovery_local() -> None:
    """DDS discovery stays on this machine unless the user chose otherwise."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def spin_nodes(executor, nodes: list[Node]) -> None:
    """spin_once in a loop: EventsExecutor.spin() ignores timers and signals in these wheels."""
    for node in nodes:
        executor.add_node(node)
    while rclpy.ok(context=executor.context):
        executor.spin_once(timeout_sec=0.1)


def run(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Init, spin until SIGINT/SIGTERM, destroy, shut down; user errors end in one line."""
    keep_discovery_local()
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        spin_nodes(EventsExecutor(), [node])
    except StartupError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
