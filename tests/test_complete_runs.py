"""Bags complete from step 1: `wait_for_subscribers` holds the sim's first observation until the
named nodes (a recorder) match every per-step topic, and a policy's first command until they
match the commands; in one process and across processes. WALKER_ROS_REPEATS sets the recorded
runs in a row (3 here; `make stress-stops`: 50)."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from processes import Process, wait_for_bag
from rclpy.node import Node
from rclpy.parameter import Parameter
from replays import replay
from rosgraph_msgs.msg import Clock

from walker_ros import bags, contract
from walker_ros.nodes.audience import full_node_name
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.recorder import RecorderNode
from walker_ros.testing import next_domain_id

RUNS, STEPS = int(os.environ.get("WALKER_ROS_REPEATS", "3")), 300


def test_node_names_resolve_like_topic_names(ros):
    node = ros.add(Node, "here", namespace="/w1")
    assert full_node_name(node, "recorder") == "/w1/recorder"
    assert full_node_name(node, "/recorder") == "/recorder"
    assert full_node_name(ros.add(Node, "root"), "recorder") == "/recorder"


class ClockCounter(Node):
    """Counts /clock messages (one a physics step) without decoding them."""

    def __init__(self, **kwargs):
        super().__init__("clock_counter", **kwargs)
        self.count = 0
        self.create_subscription(Clock, contract.CLOCK, self.on_clock, contract.STEP_QOS, raw=True)

    def on_clock(self, data: bytes) -> None:
        self.count += 1


@pytest.mark.slow
def test_the_sim_publishes_nothing_until_the_named_subscribers_match(ros, tmp_path):
    sim = ros.add_sim(wait_for_subscribers=["recorder"])
    counter = ros.add(ClockCounter)
    policy = ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(
        lambda: sim.audience.missing() and all("/recorder on" in m for m in sim.audience.missing())
    ), sim.audience.missing()  # the others matched: only the recorder is missing
    assert ros.spin_until(lambda: policy.commands.get_subscription_count() > 0)
    ros.spin_for(0.5)  # nothing may happen meanwhile
    assert counter.count == 0 and sim.physics_steps == 0
    out = tmp_path / "bag"
    recorder = ros.add(RecorderNode, parameter_overrides=[Parameter("output", value=str(out))])
    assert ros.spin_until(lambda: sim.physics_steps > STEPS, timeout=60)
    assert ros.spin_until(lambda: counter.count >= sim.physics_steps)
    recorder.close()
    (coverage,) = bags.step_coverage(out)
    assert coverage.complete and coverage.last >= STEPS


@pytest.mark.slow
def test_a_policy_holds_its_first_command_until_the_named_subscribers_match(ros, tmp_path):
    sim = ros.add_sim()
    wait = [Parameter("wait_for_subscribers", value=["recorder"])]
    policy = ros.add(PolicyNode, "random_policy", policy_act("random"), parameter_overrides=wait)
    assert ros.spin_until(lambda: policy.held is not None)  # the first observation came
    ros.spin_for(0.5)  # nothing may happen meanwhile
    assert sim.physics_steps == 1 and policy.steps == 0
    out = tmp_path / "bag"
    recorder = ros.add(RecorderNode, parameter_overrides=[Parameter("output", value=str(out))])
    assert ros.spin_until(lambda: sim.physics_steps > STEPS, timeout=60)
    recorder.close()
    assert bags.info(out).count(f"/{contract.COMMANDS}") > 0  # every one: the next test


def test_the_first_command_waits_until_the_first_observation_is_acknowledged(ros, tmp_path):
    """A reader whose side of the match lags gets the first steps late, in a burst: the sim
    holds the first answer until every reader acknowledged the first observation."""
    sim = ros.add_sim(wait_for_subscribers=["recorder"])
    recorder = ros.add(
        RecorderNode, parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))]
    )
    acknowledged = sim.audience.acknowledged
    sim.audience.acknowledged = lambda: False  # as a lagging reader's side
    policy = ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: sim.unacknowledged and policy.steps > 0)
    ros.spin_for(0.3)
    assert sim.physics_steps == 1  # the reset's observation, then nothing: the answer is held
    sim.audience.acknowledged = acknowledged
    assert ros.spin_until(lambda: sim.physics_steps > 50)
    recorder.close()
    assert len(bags.transitions(tmp_path / "bag")) > 40


def complete(bag: Path, steps: int) -> bool:
    """Steps 1..`steps` all there, and a command for each but perhaps the last."""
    (coverage,) = bags.step_coverage(bag)
    commands = bags.info(bag).count(f"/{contract.COMMANDS}")
    return coverage.complete and coverage.last == steps and commands >= steps - 1


def record_a_run(run_dir: Path) -> tuple[int, str]:
    """A recorder, and a lockstep sim and a Q-learning policy that wait for it: three
    processes started together in a fresh domain. The sim stops after one episode (1,600
    steps: the policy stands; auto_reset off), the bag is checked as it is written, then the
    three stop (policy, sim, recorder). Returns the steps and the processes' output."""
    domain_id = next_domain_id()
    out = run_dir / "bag"
    recorder = Process(["recorder", "--ros-args", "-p", f"output:={out}"], domain_id, run_dir)
    wait = ["-p", "wait_for_subscribers:=[recorder]"]
    sim_args = ["-p", "mode:=lockstep", "-p", "auto_reset:=false", *wait]
    sim = Process(["sim", "--ros-args", *sim_args], domain_id, run_dir)
    policy = Process(["qlearning_policy", "--ros-args", *wait], domain_id, run_dir)
    processes = [policy, sim, recorder]
    ended: list[int] = []

    def episode_recorded(bag: Path) -> bool:
        # From the bag, not a listener of our own: the one `episode` message is volatile,
        # and a listener that matched late (under load) would never see it.
        rows = bags.episodes(bag).rows
        ended.extend(row.steps for row in rows[:1])
        return bool(rows)

    try:
        deadline = time.monotonic() + 60
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        if not out.exists() or not wait_for_bag(out, run_dir, episode_recorded, timeout=180):
            pytest.fail("\n".join(p.output() for p in processes))
        steps = ended[0] + 1  # step 1 is the reset's observation
        recorded = wait_for_bag(out, run_dir, lambda bag: complete(bag, steps))
        codes = [p.stop(signal.SIGINT) for p in processes]
    finally:
        for p in processes:
            if p.proc.poll() is None:
                p.kill()
    output = "\n".join(p.output() for p in processes)
    assert recorded, f"{bags.step_coverage(out)}\n{output}"
    assert codes == [0, 0, 0], output
    return steps, output


@pytest.mark.slow
def test_runs_in_a_row_are_recorded_from_the_first_step(tmp_path):
    """Every step from step 1 and every command: in lockstep the answer to step k makes step
    k + 1 (the answer to the last, episode over, may still be on its way at the stop). The
    export holds every transition, whatever order the recorder heard the topics in."""
    for run in range(RUNS):
        run_dir = tmp_path / f"run_{run}"
        run_dir.mkdir()
        steps, output = record_a_run(run_dir)
        assert steps >= STEPS
        assert complete(run_dir / "bag", steps), (
            f"run {run}: {bags.step_coverage(run_dir / 'bag')}\n{output}"
        )
        # Every step exports, paired as the sim applied it: Gymnasium replays the bag exactly.
        result = bags.transitions(run_dir / "bag")
        assert (len(result), result.skipped) == (steps - 1, 0), f"run {run}"
        (row,) = bags.episodes(run_dir / "bag").rows
        assert replay(result, row.seed) == [bags.OUTCOME_TERMINATES[row.outcome]]
