"""The project's own test settings. The fixtures (`ros`, `walker_sim`) come from the package's
pytest plugin, walker_ros.testing, as for any user of walker_ros."""

import faulthandler
import os
import signal
import sys

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


# Signals whose default ends a process silently: faulthandler covers crashes, not these.
SILENT_ENDS = ("SIGTERM", "SIGHUP", "SIGQUIT", "SIGUSR1", "SIGUSR2", "SIGALRM", "SIGXCPU")


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    """A test process ended by a signal left at its default prints every thread's stack first,
    as pytest does for a crash (where pytest's faulthandler writes): pytest-xdist only says
    `node down` for a worker that died so."""
    stderr = os.dup(sys.stderr.fileno())
    for name in SILENT_ENDS:
        faulthandler.register(getattr(signal, name), file=stderr, all_threads=True, chain=True)


def pytest_collection_modifyitems(items):
    """Slow tests first: pytest-xdist hands tests out in this order, so the suite's last
    minutes are short tests on every worker, not one long test on one."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_the_session_folder(tmp_path_factory):
    """Stable-Baselines3 makes a log folder per learn() call, in /tmp unless SB3_LOGDIR says
    where: the tests' (and their subprocesses') go under pytest's own temporary folder."""
    os.environ.setdefault("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3_logs")))
