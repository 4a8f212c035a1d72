"""SIGINT/SIGTERM for every executable: installed before the heavy imports (stdlib only here).

Until the process polls `requested()` (the executor's stop timer, the trainer's loop), the first
signal raises KeyboardInterrupt, so a stop during imports, `rclpy.init` or a model load never
waits for them to finish; it is raised again every RETRY_PERIOD (SIGALRM), since a library may
swallow it. Inside `deferred()` it waits for the block's end (code that must not be cut short
halfway, such as a SWIG constructor). Once polled, a signal only sets a flag, which never takes
a lock: a handler that completed an rclpy Future could deadlock on the Future's lock held by
the code it interrupted (the executor adds a done callback to that Future on every spin).

More signals follow launch's escalation (SIGINT, SIGTERM 5 s later, then SIGKILL): one within
ESCALATION_GRACE of the first continues the stop under way, since a launch without a tty, a
script or `docker stop` signals the process group and each child too, so every node gets two
at once; one later ends the process at once, by that signal. SIGUSR1 dumps every thread's
stack (faulthandler), and so does a stop still running STOP_DEADLINE after the signal, so a
slow stop shows where it is (later in a process whose stops are slow: `set_stop_deadline`).
"""

from __future__ import annotations

import ctypes
import faulthandler
import os
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

STOP_DEADLINE = 2.0  # s from the first signal to the exit
RETRY_PERIOD = 0.2  # s between KeyboardInterrupts while the start-up goes on
ESCALATION_GRACE = 3.0  # s after the first signal in which another one continues the stop
STOP_WITH_PARENT = "WALKER_ROS_STOP_WITH_PARENT"  # "1": SIGTERM when the parent process ends
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class _State:
    installed = False
    polled = False
    signum: int | None = None
    first_signal_at = 0.0  # time.monotonic()
    interrupted = False
    deferring = 0  # nested deferred() blocks running
    deferred_interrupt = False
    exiting = 0  # nested exits_at_once() blocks running
    deadline = STOP_DEADLINE  # s from a stop's signal to its stack dump


def install() -> None:
    """Take over SIGINT, SIGTERM and SIGALRM (again: a no-op); SIGUSR1 dumps the stacks."""
    if _State.installed:
        return
    _State.installed = True
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)
    signal.signal(signal.SIGALRM, _on_alarm)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    sys.unraisablehook = _quiet_interrupts


def stop_with_parent() -> None:
    """With STOP_WITH_PARENT=1 in the environment (the launch files set it), the kernel sends
    this process SIGTERM when its parent ends: a launch that fails or is killed does not leave
    its nodes running (Linux; elsewhere nothing changes). A node started by hand is left alone,
    so `nohup walker-ros sim &` outlives its shell."""
    if os.environ.get(STOP_WITH_PARENT) != "1" or not sys.platform.startswith("linux"):
        return
    parent = os.getppid()
    if ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
        return
    if os.getppid() != parent:  # it ended before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)


def _quiet_interrupts(unraisable: sys.UnraisableHookArgs) -> None:
    """A start-up KeyboardInterrupt raised inside a __del__ or weakref callback is ignored
    there (the next one ends the start-up): no traceback for it, others as ever."""
    if not isinstance(unraisable.exc_value, KeyboardInterrupt):
        sys.__unraisablehook__(unraisable)


def requested() -> bool:
    """Whether a stop was asked for; from the first call on, signals no longer raise."""
    if not _State.polled:
        _State.polled = True
        signal.setitimer(signal.ITIMER_REAL, 0)  # an alarm left at the exit would kill it
    return _State.signum is not None


def interrupted() -> bool:
    """Whether a signal cut the start-up short (an error since then may be its doing)."""
    return _State.interrupted


def set_stop_deadline(seconds: float) -> None:
    """This process's stops may take `seconds` (a trainer finishes its updates and writes the
    checkpoint of a big replay buffer): a stop dumps its stacks that long after its signal,
    not STOP_DEADLINE; a stop already under way, that long from now."""
    _State.deadline = seconds
    if _State.signum is not None:
        faulthandler.dump_traceback_later(seconds, exit=False)  # replaces the pending dump


@contextmanager
def deferred() -> Iterator[None]:
    """A start-up KeyboardInterrupt due inside the block is raised at its end instead.

    For code a cut would leave half done: a Box2D object whose SWIG constructor is cut off
    has no C++ object, and its __del__ prints a TypeError when it is collected."""
    _State.deferring += 1
    try:
        yield
    finally:
        _State.deferring -= 1
    if _State.deferring == 0 and _State.deferred_interrupt and not _State.polled:
        _State.deferred_interrupt = False
        raise KeyboardInterrupt


@contextmanager
def exits_at_once() -> Iterator[None]:
    """A start-up stop inside the block ends the process there, exit code 0: for imports whose
    C++ aborts when a KeyboardInterrupt passes through it (torch's), where nothing is kept yet
    and waiting for the block's end would outlast the stop's deadline."""
    _State.exiting += 1
    try:
        yield
    finally:
        _State.exiting -= 1


def _interrupt() -> None:
    """Raise the start-up KeyboardInterrupt now, or at the end of a deferred() block; inside
    exits_at_once(), exit now."""
    if _State.exiting:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
    if _State.deferring:
        _State.deferred_interrupt = True
    else:
        raise KeyboardInterrupt


def _on_signal(signum: int, frame) -> None:
    if _State.signum is not None:
        if time.monotonic() - _State.first_signal_at < ESCALATION_GRACE:
            return  # the same stop, signalled twice: it goes on
        signal.signal(signum, signal.SIG_DFL)  # an escalation: ended by it, as without a handler
        os.kill(os.getpid(), signum)
    _State.signum = signum
    _State.first_signal_at = time.monotonic()
    faulthandler.dump_traceback_later(_State.deadline, exit=False)
    if not _State.polled:
        _State.interrupted = True
        signal.setitimer(signal.ITIMER_REAL, RETRY_PERIOD, RETRY_PERIOD)
        _interrupt()


def _on_alarm(signum: int, frame) -> None:
    if not _State.polled:
        _interrupt()
