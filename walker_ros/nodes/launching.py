"""What the launch files share: a node's exit ends the launch, with the node's failure in the
launch's exit code; optional tools are found before anything starts; nodes stop with it.

Only the launch files import this (launch and launch_ros come with a ROS install)."""

from __future__ import annotations

from pathlib import Path

import yaml

from walker_ros.deployment.models import SHIPPED
from walker_ros.nodes.stopping import STOP_WITH_PARENT

# Every node of a launch file gets this: it stops (SIGTERM) when its launch process ends,
# however that ends, so a launch that fails or is killed never leaves it running.
NODE_ENV = {STOP_WITH_PARENT: "1"}


class NodeFailed(RuntimeError):
    """A node of the launch exited with an error: launch logs this line and exits 1."""


def ending(name: str):
    """A node's `on_exit`: the launch shuts down, as ROS's own launch files do. A node that
    failed (exit code not 0) makes it a launch error, so `ros2 launch` exits 1 too.

    Once the launch is shutting down (Ctrl-C, another node's end) an exit is no failure: the
    node was asked to stop, and its code may not even be its own (launch reports 255 for a
    child that asyncio's watcher lost, although it exited cleanly)."""

    def on_exit(event, context):
        if context.is_shutdown:
            return None
        if event.returncode != 0:
            raise NodeFailed(f"{name} failed (exit code {event.returncode}): ending the launch")
        from launch.actions import LogInfo, Shutdown

        return [LogInfo(msg=f"{name} ended: ending the launch"), Shutdown(reason=f"{name} ended")]

    return on_exit


def require_package(package: str, wanted_by: str) -> None:
    """Raise a one-line error, before any node starts, when `package` is not installed."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        get_package_prefix(package)
    except PackageNotFoundError:
        raise RuntimeError(
            f"{wanted_by} needs the ROS package '{package}', which is not installed "
            f"(install ros-jazzy-{package.replace('_', '-')}, or leave {wanted_by} out): "
            "nothing was started"
        ) from None


def terrain_model(policy: str, hardcore: bool, params_file: str) -> str | None:
    """The model to give a policy the launch names none for: on the hardcore terrain, the
    policy's shipped hardcore model unless the params file names a model; else None (the
    policy's default)."""
    if not hardcore or "hardcore" not in SHIPPED.get(policy, {}):
        return None
    return None if _sets(yaml.safe_load(Path(params_file).read_text()), "model") else "hardcore"


def _sets(tree, name: str) -> bool:
    """Whether a params file's tree sets parameter `name` for any node."""
    if not isinstance(tree, dict):
        return False
    parameters = tree.get("ros__parameters")
    if isinstance(parameters, dict) and name in parameters:
        return True
    return any(_sets(child, name) for key, child in tree.items() if key != "ros__parameters")
