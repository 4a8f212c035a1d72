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
from walker_ros.executables import EXECUTABLES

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
    assert set(args["policy"].choices) == {p for p in POLICIES if f"{p}_policy" in EXECUTABLES}
    assert all(arg.description for arg in args.values())


def test_train_launch_declares_sims_output_and_the_run():
    args = arguments("train.launch.py")
    assert set(args) == {"sims", "params_file", "output", "seed", "hardcore", "total_steps"}


def walk_nodes(**given: str) -> list:
    """What walk.launch.py starts for these arguments (the others at their defaults)."""
    from launch.utilities import perform_substitutions

    context = LaunchContext()
    source = PythonLaunchDescriptionSource(str(LAUNCH / "walk.launch.py"))
    description = source.get_launch_description(context)
    for arg in description.get_launch_arguments():
        default = perform_substitutions(context, arg.default_value)
        context.launch_configurations[arg.name] = given.get(arg.name, default)
    (opaque,) = [e for e in description.entities if type(e).__name__ == "OpaqueFunction"]
    return opaque.execute(context)


def test_rviz_without_rviz2_is_one_error_before_any_node_starts(monkeypatch):
    from ament_index_python import packages

    installed = packages.get_package_prefix

    def not_installed(name):
        if name == "rviz2":
            raise packages.PackageNotFoundError(name)
        return installed(name)

    monkeypatch.setattr(packages, "get_package_prefix", not_installed)
    with pytest.raises(RuntimeError, match=r"'rviz2', which is not installed.*nothing was started"):
        walk_nodes(rviz="true", policy="random")
    assert len(walk_nodes(policy="random")) == 2  # the sim and the policy
