"""The project's own test settings. The fixtures (`ros`, `walker_sim`) come from the package's
pytest plugin, walker_ros.testing, as for any user of walker_ros."""

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
