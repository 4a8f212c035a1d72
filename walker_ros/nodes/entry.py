"""The executables' entry points: SIGINT/SIGTERM are handled from the first line on, before the
node modules import rclpy, numpy or torch, so a stop during start-up is a clean exit too."""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
import textwrap
from collections.abc import Callable
from functools import partial
from typing import NoReturn

from walker_ros.executables import EXECUTABLES, SUMMARIES
from walker_ros.nodes import stopping


def use_own_ros_libraries() -> None:
    """Started by a process of another ROS Python environment, this one re-executes with its
    own ROS libraries on LD_LIBRARY_PATH. The PyPI wheels add them by re-executing at start-up
    (ros_wheels_bootstrapper), guarded by a variable that children inherit: a parent that had
    it set made this environment skip that, and rclpy's imports failed (or took the parent's
    libraries). A ROS install, whose setup.bash sets the path, has no bootstrapper."""
    try:
        from ros_wheels_bootstrapper import get_ros_paths
    except ImportError:
        return
    current = os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep)
    ours = [path for path in get_ros_paths().split(os.pathsep) if path not in current]
    if ours:  # ours first: a library found in the parent's folders would shadow ours
        path = os.pathsep.join([*ours, *filter(None, current)])
        os.execve(sys.executable, sys.orig_argv, {**os.environ, "LD_LIBRARY_PATH": path})


# Where each executable's parameters are documented, with their defaults and descriptions.
PARAMETER_DOCS = {
    "sim": "docs/parameters.md#sim",
    "trainer": "docs/training.md#trainer-parameters",
    "recorder": "docs/parameters.md#recorder",
}


def help_asked(args: list[str]) -> bool:
    """`-h` or `--help` among the executable's own arguments (outside `--ros-args ... --`)."""
    ros_args = False
    for arg in args:
        if arg == "--ros-args":
            ros_args = True
        elif arg == "--":
            ros_args = False
        elif not ros_args and arg in ("-h", "--help"):
            return True
    return False


def usage(name: str) -> str:
    """What `NAME --help` prints: how to run it, what it does, where its parameters are."""
    docs = PARAMETER_DOCS.get(name, "docs/parameters.md#policy-nodes")
    summary = SUMMARIES[name]
    about = (
        f"{summary[0].upper()}{summary[1:]}. Its parameters, with their defaults and "
        f"meaning: {docs} in walker_ros's source; while it runs, `ros2 param list /{name}` and "
        f"`ros2 param describe /{name} NAME`."
    )
    return (
        f"usage: ros2 run walker_ros {name} [--ros-args -p NAME:=VALUE ...]\n"
        f"   or: walker-ros {name} [--ros-args -p NAME:=VALUE ...]\n\n"
        f"{textwrap.fill(about, 79, break_on_hyphens=False)}\n"
    )


def start(name: str, args: list[str] | None = None) -> int:
    """Run the executable `name` (EXECUTABLES); stopped before its node exists: exit code 0.
    `-h`/`--help` prints its usage instead, starting nothing."""
    if help_asked((sys.argv if args is None else args)[1:]):
        print(usage(name), end="")
        return 0
    use_own_ros_libraries()
    stopping.install()
    try:
        stopping.stop_with_parent()
        module, function = EXECUTABLES[name].split(":")
        return getattr(importlib.import_module(module), function)(args)
    except KeyboardInterrupt:
        return 0
    except Exception:
        if stopping.interrupted():
            return 0  # what a library made of the KeyboardInterrupt (numpy: an ImportError)
        raise
    finally:
        stopping.requested()  # no more KeyboardInterrupts: the exit is under way


def run_executable(name: str, args: list[str] | None = None) -> NoReturn:
    """`start` as a process: once its clean-up has run, the process ends without the
    interpreter's teardown. That teardown took seconds with torch loaded on a busy machine,
    and it restores the default signal handlers first, so the second signal of a launch that
    signals twice killed a node that had stopped cleanly (exit code -2 or -15). Every file
    the nodes write is closed by then; the standard streams are flushed here."""
    code = start(name, args)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a pipe its reader closed
            stream.flush()
    os._exit(code)


def __getattr__(name: str) -> Callable[[], NoReturn]:
    """`sim`, `td3_policy`, ...: the console scripts' functions (setup.py points them here)."""
    if name not in EXECUTABLES:
        raise AttributeError(name)
    return partial(run_executable, name)
