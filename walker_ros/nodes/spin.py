"""How every walker_ros executable runs a node: local discovery, a fast executor, clean exit."""

from __future__ import annotations

import os
import re
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from walker_ros.nodes import stopping

STEADY_CLOCK = Clock(clock_type=ClockType.STEADY_TIME)
STOP_POLL_PERIOD = 0.05  # s: how often a spinning executable looks for a stop request
HAND_OVER_TIMEOUT = 0.5  # s a stop waits for the subscribers to acknowledge the last messages
SHM_FOLDER = Path("/dev/shm")  # Fast DDS's shared-memory files (Linux)
HALF_MADE_AGE_S = 10.0  # s an empty port file stands before it counts as its dead creator's


class StartupError(Exception):
    """A user error found while starting a node (bad parameter, bad model file)."""


def prepare_dds() -> None:
    """Before rclpy.init: DDS discovery stays on this machine unless the user chose otherwise,
    and a Fast DDS port that a killed process left half made is cleared
    (`clear_half_made_ports`)."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for port in clear_half_made_ports():
        print(
            f"warning: removed {port}: a Fast DDS shared-memory port that a process killed while "
            "creating it left empty (a new node waited on it forever)",
            file=sys.stderr,
        )


def clear_half_made_ports(folder: Path | None = None, age_s: float = HALF_MADE_AGE_S) -> list[Path]:
    """Remove Fast DDS shared-memory ports (`fastrtps_portN`) empty for `age_s` whose lock no
    live process holds. A process SIGKILLed while creating one leaves the file at size 0, and
    every participant that later reaches that port number spins in boost's open_or_create,
    waiting for an initialisation that never comes: rclpy.init never returns. A live creator
    sizes its file within microseconds of making it."""
    removed = []
    now = time.time()
    for port in (folder or SHM_FOLDER).glob("fastrtps_port*"):
        if not re.fullmatch(r"fastrtps_port\d+", port.name):
            continue  # a lock file, or a port's mutex
        try:
            info = port.stat()
            if (
                info.st_size
                or now - info.st_mtime < age_s
                or fast_dds_lock_held(port.with_name(f"{port.name}_el"))
            ):
                continue
            port.unlink()
        except OSError:  # gone meanwhile, or another user's
            continue
        removed.append(port)
    return removed


def fast_dds_lock_held(lock: Path) -> bool:
    """Whether a live process holds Fast DDS's lock file `lock` (it does while it runs)."""
    import fcntl  # POSIX: where /dev/shm is

    try:
        with lock.open("rb") as file:
            fcntl.flock(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except FileNotFoundError:
        return False
    except OSError:
        return True
    return False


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


def hand_over_last_messages(node: Node, seconds: float) -> None:
    """Wait, `seconds` at most, until every reliable subscriber acknowledged what `node`
    published. A reader that fell behind (a starved recorder) gets lost samples again only
    when the writer repairs them; a writer destroyed first loses them for good."""
    deadline = time.monotonic() + seconds
    for pub in node.publishers:
        left = deadline - time.monotonic()
        if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=round(left * 1e9))):
            return


@contextmanager
def services_answering(node: Node) -> Iterator[None]:
    """Spin `node` on a thread of its own for the block: a node busy with a job (the
    trainer) still answers its parameter services, as every ROS node must."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, name="services", daemon=True)
    thread.start()
    try:
        yield
    finally:
        executor.shutdown()
        thread.join()


def run(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    work: Callable[[Node, Callable[[], bool]], int] | None = None,
) -> int:
    """Init, spin until SIGINT/SIGTERM, destroy, shut down; user errors end in one line.

    `work(node, stopped)` replaces spinning for a node with a job of its own (the trainer):
    it runs until done or until `stopped()` turns true, and returns the exit code; the node's
    services answer meanwhile, from a thread of their own.

    Signals (`stopping`) abort the start-up at once and later only set a flag, which a steady
    timer turns into the future the executor waits on: a callback is never cut off halfway
    (rclpy's own handler would invalidate the context under a publish).
    EventsExecutor.spin() ignores timers and signals in these wheels.
    """
    stopping.install()
    prepare_dds()
    node = None
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = make_node()
        if work is not None:
            with services_answering(node):
                return work(node, stopping.requested)
        done = Future()

        def poll_stop() -> None:
            if stopping.requested() and not done.done():
                done.set_result(True)

        node.create_timer(STOP_POLL_PERIOD, poll_stop, clock=STEADY_CLOCK)
        poll_stop()  # from here on a signal only asks
        executor = EventsExecutor()
        executor.add_node(node)
        spin_until_done(executor, done)
        hand_over_last_messages(node, HAND_OVER_TIMEOUT)
    except StartupError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        stopping.requested()  # no more KeyboardInterrupts: the clean-up runs to its end
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
