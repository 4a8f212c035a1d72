"""How every walker_ros executable runs a node: local discovery, a fast executor, clean exit."""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

STEADY_CLOCK = Clock(clock_type=ClockType.STEADY_TIME)


class StartupError(Exception):
    """A user error found while starting a node (bad parameter, bad model file)."""


def keep_discovery_local() -> None:
    """DDS discovery stays on this machine unless the user chose otherwise."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def spin_until_done(executor: Executor, done: Future, context: Context | None = None) -> None:
    """Spin until `done` completes or the context shuts down, in EventsExecutor's own C++ loop
    (7% more lockstep steps/s than spin_once called from Python). Its timeout returns only when
    idle; a signal handler runs inside the next callback, a timer's at the latest."""
    while not done.done() and rclpy.ok(context=context):
        executor.spin_until_future_complete(done, timeout_sec=0.1)


def spin_for(executor: Executor, node: Node, seconds: float) -> None:
    """`spin_until_done` for `seconds` (a steady timer of `node` ends it)."""
    done = Future()
    timer = node.create_timer(
        seconds, lambda: done.done() or done.set_result(True), clock=STEADY_CLOCK
    )
    spin_until_done(executor, done, node.context)
    node.destroy_timer(timer)


def run(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    work: Callable[[Node, Callable[[], bool]], None] | None = None,
) -> int:
    """Init, spin until SIGINT/SIGTERM, destroy, shut down; user errors end in one line.

    `work(node, stopped)` replaces spinning for a node with a job of its own (the trainer):
    it runs until done or until `stopped()` turns true.

    Signals only complete a future that the executor checks between callbacks, so a callback
    is never cut off halfway (rclpy's own handler would invalidate the context under a
    publish). EventsExecutor.spin() ignores timers and signals in these wheels.
    """
    keep_discovery_local()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = Future()

    def on_signal(signum: int, frame) -> None:
        if not stop.done():
            stop.set_result(signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    node = None
    try:
        node = make_node()
        if work is not None:
            work(node, stop.done)
            return 0
        executor = EventsExecutor()
        executor.add_node(node)
        spin_until_done(executor, stop)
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
