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

from walker_ros.deployment.policies import POLICIES

LAUNCH = Path(__file__).resolve().parents[1] / "launch"


def arguments(name: str) -> dict:
    source = PythonLaunchDescriptionSource(str(LAUNCH / name))
    description = source.get_launch_description(LaunchContext())
    return {arg.name: arg for arg in description.get_launch_arguments()}


WALK_ARGUMENTS = {"policy", "params_file", "namespace", "record", "bag", "rviz"}
WALK_ARGUMENTS |= {"real_time_factor", "seed", "hardcore", "model", "use_sim_time"}


def test_walk_launch_declares_what_users_change():
    args = arguments("walk.launch.py")
    assert set(args) == WALK_ARGUMENTS
    assert set(args["policy"].choices) == set(POLICIES)
    assert all(arg.description for arg in args.values())


def test_train_launch_declares_sims_output_and_the_run():
    args = arguments("train.launch.py")
    assert set(args) == {"sims", "params_file", "output", "seed", "hardcore", "total_steps"}
