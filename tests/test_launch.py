"""The launch files load and declare their arguments (needs a ROS install's launch_ros)."""

from pathlib import Path

import pytest

pytest.importorskip(
    "launch_ros",
    reason="launch and launch_ros are not on PyPI (and launch_ros needs composition_interfaces):"
    " these tests run on a ROS 2 install",
)

from launch import LaunchContext
from launch.launch_description_sources import PythonLaunchDescriptionSource

from walker_ros.policies import POLICIES

LAUNCH = Path(__file__).resolve().parents[1] / "launch"


def arguments(name: str) -> dict:
    source = PythonLaunchDescriptionSource(str(LAUNCH / name))
    description = source.get_launch_description(LaunchContext())
    return {arg.name: arg for arg in description.get_launch_arguments()}


def test_walk_launch_declares_policy_record_and_rviz():
    args = arguments("walk.launch.py")
    assert set(args) == {"policy", "params_file", "record", "bag", "rviz"}
    assert set(args["policy"].choices) == set(POLICIES)


def test_train_launch_declares_sims_and_output():
    assert set(arguments("train.launch.py")) == {"sims", "params_file", "output"}
