"""A helper process that answers requests over a pipe, for the trainer's collector and
evaluator. Spawned, never forked: a fork of a process running DDS inherits its threads' locks.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
from collections.abc import Callable
from typing import Any

STOP = "stop"  # requests are tuples: never equal to it


def _serve(connection, make_answer: Callable[..., Callable[[Any], Any]], args: tuple) -> None:
    """In the worker: answer each request with `make_answer(*args)(request)` until STOP or
    the pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the group: the parent stops us
    answer = make_answer(*args)
    try:
        while (request := connection.recv()) != STOP:
            connection.send(answer(request))
    except (EOFError, KeyboardInterrupt):  # the parent is gone, or Ctrl-C reached the group
        pass
    finally:
        getattr(answer, "close", lambda: None)()


class Worker:
    """A spawned process built as `make_answer(*args)` (picklable), answering in order."""

    def __init__(self, name: str, make_answer: Callable[..., Callable[[Any], Any]], *args):
        context = multiprocessing.get_context("spawn")
        self.connection, theirs = context.Pipe()
        self.process = context.Process(
            target=_serve, args=(theirs, make_answer, args), name=name, daemon=True
        )
        self.process.start()
        theirs.close()

    def send(self, request) -> None:
        self.connection.send(request)

    def poll(self, timeout: float = 0.0) -> bool:
        return self.connection.poll(timeout)

    def receive(self):
        """The next answer; RuntimeError (with the exit code) when the worker died instead."""
        try:
            return self.connection.recv()
        except EOFError:
            self.process.join(timeout=1)
            code = self.process.exitcode
            raise RuntimeError(f"the {self.process.name} process died (exit code {code})") from None

    def close(self, grace_s: float = 0.0) -> None:
        """Ask the worker to stop and give it `grace_s` to finish, then kill it."""
        if grace_s:
            with contextlib.suppress(BrokenPipeError, OSError):
                self.connection.send(STOP)
            self.process.join(timeout=grace_s)
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.connection.close()
