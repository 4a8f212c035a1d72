"""Walker recordings as rosbag2 folders: write, inspect, export, plot, render and repair them.

Built on rosbags, so every tool here works without a ROS graph; the recorder node
(`walker_ros/nodes/recorder.py`) is a thin adapter over `SplitWriter`. rclpy (through the
contract) is imported only by the functions that rebuild observations, never at import time.

Bags are rosbag2 version 9 folders (`metadata.yaml` plus one `.mcap` or `.db3` file) that
`ros2 bag info` and `ros2 bag play` read. A bag is never overwritten. One module a job:
`writing`, `reading` (info), `dataset` (episodes, transitions, export), `plotting`,
`rendering` and `repair` (reindex); every public name is importable from here.
"""

from walker_ros.bags.common import (
    OUTCOME_TERMINATES,
    STEP_NS,
    BagError,
    typestore,
    with_suffix,
)
from walker_ros.bags.dataset import (
    MODES,
    EpisodeReport,
    EpisodeRow,
    Transitions,
    episodes,
    export,
    format_episodes,
    transitions,
)
from walker_ros.bags.plotting import plot
from walker_ros.bags.reading import (
    BagInfo,
    StepCoverage,
    TopicInfo,
    format_info,
    format_steps,
    info,
    step_coverage,
)
from walker_ros.bags.rendering import REWARD_ATOL, render_bag_episode
from walker_ros.bags.repair import SUFFIXES, ZSTD_MAGIC, reindex
from walker_ros.bags.writing import (
    COMPRESSIONS,
    LOG_TIME_KEY,
    LOG_TIMES,
    RECEIVE_TIME,
    SIM_TIME,
    STORAGES,
    BagWriter,
    SplitWriter,
    starts_with_stamp,
)

__all__ = [
    "COMPRESSIONS",
    "LOG_TIMES",
    "LOG_TIME_KEY",
    "MODES",
    "OUTCOME_TERMINATES",
    "RECEIVE_TIME",
    "REWARD_ATOL",
    "SIM_TIME",
    "STEP_NS",
    "STORAGES",
    "SUFFIXES",
    "ZSTD_MAGIC",
    "BagError",
    "BagInfo",
    "BagWriter",
    "EpisodeReport",
    "EpisodeRow",
    "SplitWriter",
    "StepCoverage",
    "TopicInfo",
    "Transitions",
    "episodes",
    "export",
    "format_episodes",
    "format_info",
    "format_steps",
    "info",
    "plot",
    "reindex",
    "render_bag_episode",
    "starts_with_stamp",
    "step_coverage",
    "transitions",
    "typestore",
    "with_suffix",
]
