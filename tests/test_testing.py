"""The pytest plugin (walker_ros.testing) as users get it: installed by the package, the
README's test verbatim, and the example package built with colcon, tested with the plugin
and run as a ROS executable."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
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


def test_each_xdist_worker_gets_ros_domains_of_its_own(monkeypatch):
    from walker_ros import testing

    monkeypatch.delenv("PYTEST_XDIST_WORKER", raising=False)
    assert testing._domain_ids() == range(10, 96)
    for workers in (2, 3, 16):
        monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", str(workers))
        shares = []
        for index in range(workers):
            monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{index}")
            shares.append(set(testing._domain_ids()))
        assert all(shares) and set.union(*shares) <= set(range(10, 96))
        assert sum(map(len, shares)) == len(set.union(*shares))  # none shared
