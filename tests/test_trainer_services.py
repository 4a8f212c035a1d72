"""A training trainer answers its parameter services, as every ROS node must (`ros2 param
dump /trainer` mid-run), whether it learns from a local env or from a sim over ROS."""

from __future__ import annotations

import signal
import time

import pytest
from processes import CpuWait, Process
from rcl_interfaces.srv import GetParameters
from rclpy.node import Node

from walker_ros.testing import next_domain_id
from walker_ros.testing.harness import RosHarness

pytestmark = pytest.mark.slow
ANSWER_DEADLINE = 1.0  # s for one get_parameters request while the trainer learns, not
# counting the time the trainer (or this test) waited for a CPU: a loaded machine's, not its
FIRST_ANSWER_TIMEOUT = 30.0  # s for the first, which waits for the reply's discovery too


def trainer_args(out, source: str) -> list[str]:
    params = [f"output:={out}", f"source:={source}", "learning_starts:=100"]
    params += ["eval_interval:=0", "checkpoint_interval:=1000000", "parallel:=false"]
    return ["trainer", "--ros-args", *[arg for p in params for arg in ("-p", p)]]


@pytest.mark.parametrize("source", ["local", "ros"])
def test_a_learning_trainer_answers_get_parameters_within_a_second(tmp_path, source):
    domain_id = next_domain_id()
    sim_args = ["sim", "--ros-args", "-p", "mode:=lockstep"]
    sims = [Process(sim_args, domain_id, tmp_path)] if source == "ros" else []
    trainer = Process(trainer_args(tmp_path / "run", source), domain_id, tmp_path)
    try:
        assert trainer.wait_for("episode 0:", timeout=120), trainer.output()
        with RosHarness(domain_id=domain_id) as ros:
            client = ros.add(Node, "asker").create_client(GetParameters, "/trainer/get_parameters")
            assert client.wait_for_service(timeout_sec=FIRST_ANSWER_TIMEOUT), trainer.output()
            request = GetParameters.Request(names=["total_steps", "source"])
            first = client.call_async(request)
            assert ros.spin_until(first.done, timeout=FIRST_ANSWER_TIMEOUT), trainer.output()
            values = first.result().values
            assert (values[0].integer_value, values[1].string_value) == (500_000, source)
            cpu_wait = CpuWait(trainer.proc.pid)
            for _ in range(5):
                started, waited = time.monotonic(), cpu_wait.since_start()
                answer = client.call_async(request)
                assert ros.spin_until(answer.done, timeout=FIRST_ANSWER_TIMEOUT)
                own = time.monotonic() - started - (cpu_wait.since_start() - waited)
                assert own < ANSWER_DEADLINE, f"answered in {own:.2f} s of its own"
                time.sleep(0.2)
        assert trainer.proc.poll() is None, trainer.output()  # still learning all along
        assert trainer.stop(signal.SIGINT) == 0, trainer.output()
    finally:
        trainer.stop(signal.SIGKILL)
        for sim in sims:
            sim.stop(signal.SIGKILL)
