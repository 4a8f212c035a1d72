"""How every walker_ros executable runs a node: local discovery, a fast executor, clean exit."""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


class StartupError(Exception):
    """A user error found while starting a node (bad parameter, bad model file)."""


def keep_discovery_local() -> None:
    """DDS discovery stays on this machine unless the user chose otherwise."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def run(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    work: Callable[[Node, Callable[[], bool]], None] | None = None,
) -> int:
    """Init, spin until SIGINT/SIGTERM, destroy, shut down; user errors end in one line.

    `work(node, stopped)` replaces spinning for a node with a job of its own (the trainer):
    it runs until done or until `stopped()` turns true.

    Signals only raise a flag that the loop checks between callbacks, so a callback is never
    cut off halfway (rclpy's own handler would invalidate the context under a publish).
    EventsExecutor.spin() ignores timers and signals in these wheels: spin_once in a loop.
    """
    keep_discovery_local()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stop.append(signum))
    node = None
    try:
        node = make_node()
        if work is not None:
            work(node, lambda: bool(stop))
            return 0
        executor = EventsExecutor()
        executor.add_node(node)
        while not stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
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
