"""What the launch files rely on, without launch: nodes that stop with their launch process
however it ends, and a node's failure as a launch error (tests/test_launch.py loads the files
themselves where launch is installed)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from processes import WALKER_ROS

from walker_ros.nodes.launching import NODE_ENV, NodeFailed, ending, terrain_model
from walker_ros.testing import next_domain_id

# A stand-in for a launch process: starts one node, says its pid, then waits to be killed.
PARENT = """
import subprocess, sys, time
node = subprocess.Popen(sys.argv[1:], stdout=open("node.log", "w"), stderr=subprocess.STDOUT)
print(node.pid, flush=True)
time.sleep(3600)
"""


def alive(pid: int) -> bool:
    """Whether `pid` runs (a zombie has ended: only its exit status is left)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def wait_until(condition, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def recorder_under_a_parent(tmp_path: Path, env: dict) -> tuple[subprocess.Popen, int]:
    """A recorder started by a stand-in parent, once it is ready: (the parent, its pid)."""
    args = ["recorder", "--ros-args", "-p", f"output:={tmp_path / 'bag'}"]
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT, str(WALKER_ROS), *args],
        cwd=tmp_path,
        env={**os.environ, "ROS_DOMAIN_ID": str(next_domain_id()), **env},
        stdout=subprocess.PIPE,
        text=True,
    )
    pid = int(parent.stdout.readline())
    log = tmp_path / "node.log"
    assert wait_until(lambda: "recorder ready" in log.read_text(), 60), log.read_text()
    return parent, pid


@pytest.mark.slow
def test_a_launched_node_stops_cleanly_when_its_launch_process_is_killed(tmp_path):
    parent, pid = recorder_under_a_parent(tmp_path, NODE_ENV)
    parent.kill()
    parent.wait()
    assert wait_until(lambda: not alive(pid), 20), "the recorder outlived its launch"
    output = (tmp_path / "node.log").read_text()
    assert "Traceback" not in output, output
    assert (tmp_path / "bag" / "metadata.yaml").is_file(), output  # the bag was closed


@pytest.mark.slow
def test_a_node_started_by_hand_outlives_its_parent(tmp_path):
    """`nohup walker-ros recorder &` from a shell that then closes keeps recording."""
    parent, pid = recorder_under_a_parent(tmp_path, {})
    try:
        parent.kill()
        parent.wait()
        time.sleep(1.0)  # what the launched node took to begin its stop, many times over
        assert alive(pid)
    finally:
        os.kill(pid, signal.SIGINT)
    assert wait_until(lambda: not alive(pid), 20)
    assert (tmp_path / "bag" / "metadata.yaml").is_file()


RUNNING, SHUTTING_DOWN = SimpleNamespace(is_shutdown=False), SimpleNamespace(is_shutdown=True)


def test_a_failed_node_is_a_launch_error_naming_it_and_its_exit_code():
    on_exit = ending("recorder")
    with pytest.raises(NodeFailed, match=r"recorder failed \(exit code 2\)"):
        on_exit(SimpleNamespace(returncode=2), RUNNING)
    with pytest.raises(NodeFailed, match=r"exit code -9"):
        on_exit(SimpleNamespace(returncode=-9), RUNNING)


@pytest.mark.parametrize("code", [0, 255, -2, -15])
def test_a_node_that_ends_while_the_launch_shuts_down_is_no_failure(code):
    """Ctrl-C or another node's end: 255 is what launch reports for a child that asyncio's
    watcher lost although it exited cleanly; a signal's code is the stop that was asked."""
    assert ending("sim")(SimpleNamespace(returncode=code), SHUTTING_DOWN) is None


CONFIG = Path(__file__).resolve().parents[1] / "config"


def test_the_hardcore_terrain_gets_the_policys_hardcore_model_unless_the_params_name_one(
    tmp_path,
):
    walk = str(CONFIG / "walk.yaml")
    assert terrain_model("td3", True, walk) == "hardcore"
    assert terrain_model("td3", False, walk) is None
    assert terrain_model("lstm", True, walk) is None  # it ships no hardcore model
    named = tmp_path / "named.yaml"
    named.write_text("w1:\n  td3_policy:\n    ros__parameters:\n      model: late\n")
    assert terrain_model("td3", True, str(named)) is None
