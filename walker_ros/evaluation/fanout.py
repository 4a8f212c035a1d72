"""An experiment's independent pieces (episodes, rows, snapshots, seeds): one after the other in
this process, or as Ray tasks, on a local Ray this command starts or on a cluster by address.

`--jobs 1` without an address runs in process (no Ray start-up); `--jobs N` starts a local
Ray with N CPUs, kept on loopback; `--address` (or `RAY_ADDRESS`) joins that cluster and uses
all of it. Results come back in the pieces' order whoever ran them, so they equal the serial
run's for the same seeds.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

# A local Ray on Linux listens and connects on the host's address unless told to stay on
# loopback; the usage report would phone home. Neither for a Ray this command starts.
LOCAL_RAY_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}


CONNECT_TIMEOUT = 5.0  # s to reach a cluster's head before Ray's own minutes of retries


class FanoutError(Exception):
    """A fanned-out run could not go on; its one line is what the user sees."""


class TaskFailed(FanoutError):
    """A piece failed where it ran; the message names the piece, the node and the cause."""


class ClusterUnreachable(FanoutError):
    """No Ray head answers at the address given; the message says what to check."""


def reach_head(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise ClusterUnreachable unless something listens at the head's HOST:PORT (`auto`,
    Ray's own lookup of a local cluster, is left to Ray)."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise ClusterUnreachable(f"--address {address}: give the Ray head's HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as err:
        raise ClusterUnreachable(
            f"no Ray head answers at {address} ({err.strerror or err}): check that "
            f"`ray start --head --port {port}` runs there, that {host} is the head's own "
            "interface address (the one `ray start` printed), and that RAY_AUTH_MODE=token "
            "is set here as on the head"
        ) from None


def add_arguments(parser: argparse.ArgumentParser, pieces: str, jobs: int | None = None) -> None:
    """--jobs (default `jobs`, else this machine's CPUs up to 2) and --address."""
    parser.add_argument(
        "--jobs",
        type=int,
        default=jobs or min(2, os.cpu_count() or 1),
        help=f"{pieces} at once on a local Ray; 1: one after the other here, no Ray",
    )
    parser.add_argument(
        "--address",
        default=None,
        help="a Ray cluster to run on (host:port of its head; default $RAY_ADDRESS)",
    )


def this_node() -> str:
    """Where a piece runs: the Ray node's address in a Ray task, else this host's name."""
    ray = sys.modules.get("ray")  # a Ray task has it imported; nothing else needs it
    if ray is not None and ray.is_initialized():
        return ray.util.get_node_ip_address()
    return socket.gethostname()


class Fanout:
    """Runs `fn(*args)` for each args tuple; `with Fanout(jobs, address) as fan: fan.map(...)`."""

    def __init__(
        self,
        jobs: int = 1,
        address: str | None = None,
        cpus_per_piece: int = 1,
        always_ray: bool = False,
    ):
        if jobs < 1:
            raise ValueError("jobs must be at least 1")
        self.jobs = jobs
        self.cpus_per_piece = cpus_per_piece
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self.uses_ray = always_ray or self.address is not None or jobs > 1
        self._started = False
        self._set_env: list[str] = []
        self._saved_constants: dict[str, Any] = {}  # ray_constants this Fanout changed

    def __enter__(self) -> Fanout:
        if self.uses_ray:
            self._start_ray()
        return self

    def __exit__(self, *exc) -> None:
        if self._started:
            import ray

            ray.shutdown()
            self._started = False
        for name in self._set_env:  # the process as it was
            os.environ.pop(name, None)
        self._set_env.clear()
        if self._saved_constants:
            from ray._private import ray_constants

            for name, value in self._saved_constants.items():
                setattr(ray_constants, name, value)
            self._saved_constants.clear()

    def describe(self) -> str:
        """Where the pieces run: in process, or the Ray cluster's live nodes and their CPUs."""
        if not self.uses_ray:
            return "in this process (no Ray)"
        import ray

        nodes = [n for n in ray.nodes() if n.get("Alive")]
        listed = ", ".join(
            f"{n['NodeManagerAddress']} ({int(n['Resources'].get('CPU', 0))} CPUs)" for n in nodes
        )
        where = f"the Ray cluster at {self.address}" if self.address else "a local Ray"
        return f"on {where}: {len(nodes)} node{'s' * (len(nodes) != 1)}, {listed}"

    def _set_constant(self, name: str, value: Any) -> None:
        """Set one of Ray's import-time constants until this Fanout exits."""
        from ray._private import ray_constants

        self._saved_constants.setdefault(name, getattr(ray_constants, name))
        setattr(ray_constants, name, value)

    def _start_ray(self) -> None:
        import logging

        if self.address is None:  # for the processes Ray starts, and for Ray if not yet imported
            self._set_env = [name for name in LOCAL_RAY_ENV if name not in os.environ]
            os.environ.update({name: LOCAL_RAY_ENV[name] for name in self._set_env})
        import ray

        if self.address is None and os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] == "0":
            # Ray read the variable when it was first imported, perhaps before this.
            self._set_constant("ENABLE_RAY_CLUSTER", False)

        if ray.is_initialized():  # a caller's own Ray (a notebook, a test): use it as it is
            return
        # Ray's core takes SIGTERM among its crash signals and, at ray.shutdown(), leaves it at
        # the default: a stop's second signal during or after the shutdown would kill the node.
        self._set_constant("RAY_DISABLE_FAILURE_SIGNAL_HANDLER", True)
        if self.address:
            reach_head(self.address)
            options = {"address": self.address}
        else:  # a Ray of its own, even where `ray start` left a cluster's address behind
            options = {"address": "local", "num_cpus": self.jobs * self.cpus_per_piece}
        # Token authentication is on; its notice at start-up says so on every run.
        logging.getLogger("ray._private.authentication").setLevel(logging.ERROR)
        handlers = _stop_handlers()
        try:
            ray.init(
                **options,
                include_dashboard=False,
                logging_level=logging.WARNING,
                log_to_driver=True,
            )
        except ConnectionError as err:  # a head that listens but will not take this driver
            if not self.address:
                raise
            raise ClusterUnreachable(
                f"the Ray head at {self.address} refused this run ({str(err).splitlines()[0]}): "
                "check that RAY_AUTH_MODE=token and the head's token are set here too"
            ) from None
        # Ray's core takes SIGTERM for itself (it exits 1): a node's stop stays the node's.
        for signum, handler in handlers.items():
            signal.signal(signum, handler)
        self._started = True

    def map(
        self,
        fn: Callable[..., Any],
        pieces: Sequence[tuple],
        on_result: Callable[[int, Any], None] | None = None,
        names: Sequence[str] | None = None,
        in_order: bool = False,
    ) -> list:
        """`fn(*piece)` for every piece, in the pieces' order; `on_result(index, result)` as
        each one ends (`in_order`: as soon as the pieces before it have too). A failure raises
        TaskFailed."""
        names = names or [f"piece {i}" for i in range(len(pieces))]
        if on_result is not None and in_order and self.uses_ray:
            on_result = _in_order(on_result)
        if not self.uses_ray:
            results = []
            for index, piece in enumerate(pieces):
                try:
                    results.append(fn(*piece))
                except Exception as err:
                    raise TaskFailed(f"{names[index]} failed: {_cause(err)}") from err
                if on_result is not None:
                    on_result(index, results[-1])
            return results
        return self._map_on_ray(fn, pieces, on_result, names)

    def _map_on_ray(self, fn, pieces, on_result, names) -> list:
        import ray

        module = sys.modules.get(fn.__module__)
        if module is not None and not fn.__module__.startswith(("walker_ros.", "__main__")):
            # a script's or a test's function: its module is not importable where tasks run
            ray.cloudpickle.register_pickle_by_value(module)
        task = ray.remote(_on_node).options(
            num_cpus=self.cpus_per_piece, max_retries=0, name=fn.__name__
        )
        pending = {task.remote(fn, *piece): i for i, piece in enumerate(pieces)}
        results: list = [None] * len(pieces)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            index = pending.pop(done[0])
            try:
                results[index] = ray.get(done[0])
            except ray.exceptions.RayError as err:
                for ref in pending:
                    ray.cancel(ref, force=True)
                cause = getattr(err, "cause", None)
                if isinstance(cause, TaskFailed):  # the piece raised: where and why
                    raise TaskFailed(f"{names[index]} failed {cause}") from None
                # Ray could not run it (a worker or node died): its first line
                raise TaskFailed(f"{names[index]} failed: {_cause(err).splitlines()[0]}") from None
            if on_result is not None:
                on_result(index, results[index])
        return results


def _stop_handlers() -> dict[int, Any]:
    """This process's own SIGINT and SIGTERM handlers (none off the main thread, where they
    cannot be set again, nor where Python did not install them)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    return {sig: handler for sig, handler in handlers.items() if handler is not None}


def _in_order(on_result: Callable[[int, Any], None]) -> Callable[[int, Any], None]:
    """`on_result` called in index order: each result waits for those before it."""
    waiting: dict[int, Any] = {}
    next_index = 0

    def arrived(index: int, result: Any) -> None:
        nonlocal next_index
        waiting[index] = result
        while next_index in waiting:
            on_result(next_index, waiting.pop(next_index))
            next_index += 1

    return arrived


def _on_node(fn: Callable[..., Any], *args):
    """A Ray task: the piece with DDS kept on this node, as every entry point keeps it; its
    failure says where it happened."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        return fn(*args)
    except Exception as err:
        raise TaskFailed(f"on Ray node {this_node()}: {_cause(err)}") from None


def _cause(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}"
