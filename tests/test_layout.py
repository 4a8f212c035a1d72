"""The package is a real ament_python package: colcon installs every executable where
`ros2 run walker_ros <exe>` looks, and each one starts and stops cleanly."""

import itertools
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from processes import Process

from walker_ros.executables import EXECUTABLES
from walker_ros.testing import next_domain_id

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).with_name("colcon")


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    work = tmp_path_factory.mktemp("colcon")
    src = work / "src" / "walker_ros"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".venv", ".git", "build", "install", "log", "*.egg-info", "__pycache__", "examples"
        ),
    )
    result = subprocess.run(
        [
            str(COLCON),
            "--log-base",
            str(work / "log"),
            "build",
            "--base-paths",
            str(work / "src"),
            "--build-base",
            str(work / "build"),
            "--install-base",
            str(work / "install"),
        ],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return work / "install"


def ros_env(install: Path) -> dict:
    site = next((install / "walker_ros" / "lib").glob("python3*/site-packages"))
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(install / "walker_ros")
    env["PYTHONPATH"] = os.pathsep.join([str(site), env.get("PYTHONPATH", "")])
    env["ROS_DOMAIN_ID"] = str(next_domain_id())
    return env


@pytest.mark.slow
def test_colcon_installs_the_ament_layout(colcon_install):
    prefix = colcon_install / "walker_ros"
    assert (prefix / "share/ament_index/resource_index/packages/walker_ros").is_file()
    assert (prefix / "share/walker_ros/package.xml").is_file()
    assert list((prefix / "share/walker_ros/msg_docs").glob("*.md"))
    for launch in ("walk.launch.py", "train.launch.py"):
        assert (prefix / "share/walker_ros/launch" / launch).is_file()
    for config in ("walk.yaml", "train_ros.yaml"):
        assert (prefix / "share/walker_ros/config" / config).is_file()
    assert (prefix / "share/walker_ros/rviz/walker.rviz").is_file()
    for exe in EXECUTABLES:
        assert os.access(prefix / "lib/walker_ros" / exe, os.X_OK), exe


@pytest.mark.slow
def test_ros2_run_finds_every_executable(colcon_install):
    code = (
        "from ament_index_python import get_package_prefix; import os, sys;"
        "p = get_package_prefix('walker_ros');"
        "exes = [os.path.join(p, 'lib', 'walker_ros', e) for e in sys.argv[1:]];"
        "print(all(os.access(e, os.X_OK) for e in exes))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *EXECUTABLES],
        env=ros_env(colcon_install),
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "True"


@pytest.mark.slow
def test_setup_bash_sets_up_the_install_space(colcon_install):
    """What the README says: `source install/setup.bash`, then the executables (here the bag
    tools, as `ros2 run walker_ros walker-ros bag` finds them) run from the install space."""
    assert (colcon_install / "setup.bash").is_file()
    script = (
        'source "$1/setup.bash" && '
        'prefix=$("$2" -c "from ament_index_python import get_package_prefix as p;'
        " print(p('walker_ros'))\") && "
        '"$prefix/lib/walker_ros/walker-ros" bag --help && '
        '"$2" -c "import walker_ros; print(walker_ros.__file__)"'
    )
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH")}
    out = subprocess.run(
        ["bash", "-c", script, "bash", str(colcon_install), sys.executable],
        env=env,
        cwd=colcon_install,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "usage: walker-ros bag" in out.stdout
    assert Path(out.stdout.strip().splitlines()[-1]).is_relative_to(colcon_install)


@pytest.mark.slow
def test_installed_code_is_the_one_that_runs(colcon_install):
    """Not the editable checkout: the installed tree must hold every module by itself."""
    code = "import walker_ros.nodes.sim, walker_ros.nodes.policy; print(walker_ros.__file__)"
    out = subprocess.run(
        [sys.executable, "-c", code],
        env=ros_env(colcon_install),
        cwd=colcon_install,
        capture_output=True,
        text=True,
        check=True,
    )
    assert Path(out.stdout.strip()).is_relative_to(colcon_install)


@pytest.mark.slow
def test_installed_executables_start_and_stop_on_signals(colcon_install):
    """Each installed executable starts and stops cleanly, on SIGINT and SIGTERM in turn
    (test_signals stops every one with both, at random moments)."""
    env = ros_env(colcon_install)
    lib = colcon_install / "walker_ros/lib/walker_ros"
    domain_id = next_domain_id()
    for exe, sig in zip(EXECUTABLES, itertools.cycle([signal.SIGINT, signal.SIGTERM])):
        process = Process([], domain_id, colcon_install, program=lib / exe, env=env)
        started = process.wait_for("ready", timeout=60)
        assert started and process.proc.poll() is None, f"{exe}: {process.output()}"
        assert process.stop(sig) == 0, f"{exe}: {process.output()}"
        assert "Traceback" not in process.output()


@pytest.mark.parametrize("program", ["sim", "walker-ros"])
def test_an_executable_starts_from_another_ros_python_environment(tmp_path, program):
    """A parent of another venv with the ROS wheels (a harness, a tool, a launch under another
    interpreter) passes on the wheels' bootstrap guard and its own LD_LIBRARY_PATH: rclpy
    failed to import (librcl_action.so: cannot open shared object file)."""
    env = {**os.environ, "_ROS_WHEELS_BOOTSTRAP_COMPLETE": "1"}
    env["LD_LIBRARY_PATH"] = str(tmp_path / "other_venv" / "lib")
    args = [] if program == "sim" else ["sim"]
    executable = Path(sys.executable).with_name(program)
    process = Process(args, next_domain_id(), tmp_path, program=executable, env=env)
    started = process.wait_for("sim ready", timeout=60)
    assert started and process.proc.poll() is None, process.output()
    assert process.stop(signal.SIGINT) == 0, process.output()
    assert "Traceback" not in process.output()
