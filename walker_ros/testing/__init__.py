"""The walker_ros pytest plugin (a `pytest11` entry point: installing walker_ros is enough).

Fixtures:

- `ros`: a `walker_ros.testing.harness.RosHarness`: a fresh context in a domain id of its own,
  loopback discovery, an EventsExecutor; every node made with `ros.add` is destroyed at the
  end. `ros.run_episodes(policy, n)` runs a policy node or an `act(obs)` function on a sim
  and returns the `Evaluation` that `walker-ros evaluate` prints.
- `walker_sim`: a lockstep `sim` node in `ros`; parameters from the test's
  `@pytest.mark.walker_sim(seed=3, hardcore=False, ...)` marker.

rclpy is imported when a fixture is first used, not when pytest starts.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import IO, TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from walker_ros.nodes.sim import SimNode
    from walker_ros.testing.harness import RosHarness


DOMAINS = range(10, 100)  # 0 (ROS's default) and the low ids are left to the user's own
LEASES_HELD = 4  # a test's subprocesses may outlive it by a test or two
_LEASE_DIR = Path(tempfile.gettempdir()) / "walker_ros_domains"
_leases: deque[IO[bytes]] = deque()
_next = itertools.count(os.getpid() * 7)  # a per-process start: leases are found at once


def _lease(domain_id: int) -> IO[bytes] | None:
    """The domain's lock file, locked by this open file, or None where another one holds it
    (another pytest run, an xdist worker, or this process's own recent leases). The kernel
    drops the lock when the process ends, however it ends."""
    _LEASE_DIR.mkdir(exist_ok=True)
    # Held past this call, until the lease ends: no context manager.
    lock = open(_LEASE_DIR / f"{domain_id}.lock", "wb")  # noqa: SIM115
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return None
    return lock


def next_domain_id() -> int:
    """A ROS domain id for one test (10..99) that no other process on this machine holds:
    test runs beside each other, and their xdist workers, never share one. The domain stays
    leased until this process has taken LEASES_HELD more, so the nodes a test started are
    gone before another test gets it."""
    for _ in range(len(DOMAINS)):
        domain_id = DOMAINS[next(_next) % len(DOMAINS)]
        lock = _lease(domain_id)
        if lock is not None:
            _leases.append(lock)
            while len(_leases) > LEASES_HELD + 1:
                _leases.popleft().close()
            return domain_id
    raise RuntimeError(f"every ROS domain {DOMAINS.start}..{DOMAINS.stop - 1} is held by tests")


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "walker_sim(**parameters): the sim parameters of the walker_sim fixture"
    )


@pytest.fixture
def ros() -> Iterator[RosHarness]:
    """Nodes in one process, isolated from every other test and process."""
    from walker_ros.testing.harness import RosHarness

    with RosHarness(domain_id=next_domain_id()) as harness:
        yield harness


@pytest.fixture
def walker_sim(ros: RosHarness, request: pytest.FixtureRequest) -> SimNode:
    """A lockstep sim (seed 0 unless the `walker_sim` marker sets parameters)."""
    marker = request.node.get_closest_marker("walker_sim")
    return ros.add_sim(**(marker.kwargs if marker else {}))
