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

import itertools
import os
from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from walker_ros.nodes.sim import SimNode
    from walker_ros.testing.harness import RosHarness


def _domain_ids() -> range:
    """Domains 10..95 (96..99 are left to tests that need a fixed one); each pytest-xdist
    worker (`pytest -n N`) gets a share of its own, so parallel workers never meet."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")  # gw0, gw1, ...
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if not worker.startswith("gw") or workers < 2:
        return range(10, 96)
    share = 86 // workers
    first = 10 + int(worker[2:]) % workers * share
    return range(first, first + share)


# Moved along per test, from a per-process start, so runs beside each other rarely meet.
_domain_range = _domain_ids()
_domains = itertools.count(os.getpid() * 7)


def next_domain_id() -> int:
    """A ROS domain id for one test (10..95, or this xdist worker's share, cycling from a
    per-process start)."""
    return _domain_range[next(_domains) % len(_domain_range)]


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
