"""The project's own test settings. The fixtures (`ros`, `walker_sim`) come from the package's
pytest plugin, walker_ros.testing, as for any user of walker_ros."""

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def pytest_collection_modifyitems(items):
    """Slow tests first: pytest-xdist hands tests out in this order, so the suite's last
    minutes are short tests on every worker, not one long test on one."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
