"""The pytest plugin (walker_ros.testing) as users get it: installed by the package, the
README's test verbatim, and the example package built with colcon, tested with the plugin
and run as a ROS executable."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from collections import deque
from importlib.metadata import entry_points
from pathlib import Path

import pytest
from processes import Process
from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "walker_heuristic"
COLCON = Path(sys.executable).with_name("colcon")


def test_installing_walker_ros_installs_the_plugin():
    plugins = {ep.name: ep.value for ep in entry_points(group="pytest11")}
    assert plugins["walker_ros"] == "walker_ros.testing"


def test_the_readme_shows_a_test_of_the_project_verbatim():
    readme = (ROOT / "README.md").read_text()
    example = (ROOT / "tests" / "test_readme_example.py").read_text()
    assert f"```python\n{example}```" in readme


def test_every_node_is_destroyed_and_the_context_shut_down(ros):
    destroyed = []

    class Counted(Node):
        def destroy_node(self) -> None:
            destroyed.append(self.get_name())
            super().destroy_node()

    ros.add(Counted, "a")
    ros.add(Counted, "b")
    ros.close()
    assert destroyed == ["a", "b"] and not ros.nodes and not ros.context.ok()


@pytest.mark.walker_sim(seed=7, hardcore=True)
def test_the_marker_sets_the_sim_parameters(walker_sim):
    assert walker_sim.get_parameter("mode").value == "lockstep"
    assert walker_sim.get_parameter("seed").value == 7
    assert walker_sim.get_parameter("hardcore").value is True


def test_run_episodes_times_out_without_a_policy(ros):
    with pytest.raises(TimeoutError, match="0 of 1 episodes"):
        ros.run_episodes(None, 1, ros.add_sim(), timeout=0.5)


@pytest.fixture(scope="module")
def example_install(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("example")
    shutil.copytree(EXAMPLE, work / "src" / EXAMPLE.name)
    spaces = ["--build-base", str(work / "build"), "--install-base", str(work / "install")]
    result = subprocess.run(
        [str(COLCON), "--log-base", str(work / "log"), "build", "--base-paths", "src", *spaces],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return work


def example_env(work: Path, domain_id: int) -> dict:
    prefix = work / "install" / EXAMPLE.name
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(PYTHONPATH=str(site), ROS_DOMAIN_ID=str(domain_id))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), env.get("AMENT_PREFIX_PATH", "")])
    return env


@pytest.mark.slow
def test_the_example_package_passes_its_own_tests(example_install):
    """Its tests, run by pytest with the plugin that installing walker_ros brought."""
    tests = example_install / "src" / EXAMPLE.name / "test"
    script = "import walker_heuristic, sys; print(walker_heuristic.__file__)"
    env = example_env(example_install, 0)
    where = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
    )
    assert Path(where.stdout.strip()).is_relative_to(example_install / "install")
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tests)],
        cwd=tests,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "4 passed" in result.stdout


@pytest.mark.slow
def test_the_example_executable_walks_the_sim(example_install, ros):
    """`ros2 run walker_heuristic heuristic_policy` in its own process, the sim in this one."""
    exe = example_install / "install" / EXAMPLE.name / "lib" / EXAMPLE.name / "heuristic_policy"
    process = Process(
        [],
        ros.domain_id,
        example_install,
        program=exe,
        env=example_env(example_install, ros.domain_id),
    )
    try:
        assert process.wait_for("heuristic_policy ready", timeout=60), process.output()
        result = ros.run_episodes(None, 1, ros.add_sim(seed=0), timeout=120)
        assert result.returns[0] > 250, process.output()  # seed 0's first walk: 304.7
    finally:
        assert process.stop(signal.SIGINT) == 0, process.output()
    assert "Traceback" not in process.output()


HOLD_DOMAINS = """
import sys
from pathlib import Path
from walker_ros import testing
testing._LEASE_DIR = Path(sys.argv[1])
print(*[testing.next_domain_id() for _ in range(testing.LEASES_HELD + 1)], flush=True)
sys.stdin.read()
"""


def test_no_two_processes_hold_one_ros_domain(monkeypatch, tmp_path):
    """Another pytest run or xdist worker beside this one never gets a domain this one holds,
    nor this one the other's; this process's last leases stay its own. (Leases of a folder of
    this test's own: the real ones are the other tests'.)"""
    from walker_ros import testing

    monkeypatch.setattr(testing, "_LEASE_DIR", tmp_path)
    monkeypatch.setattr(testing, "_leases", deque())
    other = subprocess.Popen(
        [sys.executable, "-c", HOLD_DOMAINS, str(tmp_path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )
    try:
        theirs = {int(d) for d in other.stdout.readline().split()}
        assert len(theirs) == testing.LEASES_HELD + 1
        mine = [testing.next_domain_id() for _ in range(2 * len(testing.DOMAINS))]
        assert not theirs & set(mine) and len(set(mine)) == len(testing.DOMAINS) - len(theirs)
        recent = mine[-testing.LEASES_HELD - 1 :]
        assert len(set(recent)) == len(recent)
        with monkeypatch.context() as patch:
            held = min(theirs)
            patch.setattr(testing, "DOMAINS", range(held, held + 1))
            with pytest.raises(RuntimeError, match=f"every ROS domain {held}..{held} is held"):
                testing.next_domain_id()
    finally:
        other.communicate(b"", timeout=30)
    after = {testing.next_domain_id() for _ in range(len(testing.DOMAINS))}
    assert theirs <= after  # their leases ended with their process
