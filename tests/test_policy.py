"""The public policy API: `policy_node(act)` with `reset()` at episode starts, the last
command, parameters declared on the node, and the one-time latency warning."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from processes import WALKER_ROS
from rclpy.node import Node
from rclpy.parameter import Parameter

from walker_ros import policy_node
from walker_ros.deployment.models import model_path
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.nodes.policy import PolicyNode
from walker_ros.nodes.spin import StartupError
from walker_ros.testing import next_domain_id


class Phased:
    """Leans one way for 10 steps after each reset, then the other: its returns depend on
    exactly where the resets fall. Falls within a few dozen steps."""

    def __init__(self):
        self.t = 0
        self.resets = 0

    def reset(self) -> None:
        self.t = 0
        self.resets += 1

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.t += 1
        sign = 1.0 if self.t <= 10 else -1.0
        return np.clip(sign * np.array([obs[0], -obs[4], obs[1], obs[9]]) * 8.0, -1.0, 1.0)


def test_reset_comes_at_each_episodes_first_observation(ros):
    local = evaluate(Phased(), 4, seed=1)
    act = Phased()
    through_ros = ros.run_episodes(act, 4, ros.add_sim(seed=1), timeout=60)
    assert through_ros.returns == local.returns
    assert through_ros.steps == local.steps
    assert act.resets in (4, 5)  # the fifth episode may have started when the fourth ended


def test_parameters_are_declared_on_the_node_and_the_last_command_is_kept(ros):
    def make_act(node: PolicyNode):
        gain = node.declare_parameter("gain", 1.0).value
        return lambda obs: np.full(4, gain * 2.0, dtype=np.float32)  # clipped to 1 when sent

    overrides = [Parameter("gain", value=0.25)]
    node = ros.add(policy_node, make_act=make_act, name="gained", parameter_overrides=overrides)
    assert node.get_parameter("gain").value == 0.25
    np.testing.assert_array_equal(node.last_action, np.zeros(4))
    ros.run_episodes(node, 1, ros.add_sim(), timeout=60)
    np.testing.assert_array_equal(node.last_action, np.full(4, 0.5, dtype=np.float32))


def test_one_warning_when_a_step_is_over_the_latency_budget(ros, capfd):
    def slow(obs: np.ndarray) -> np.ndarray:
        time.sleep(0.003)  # a slow inference, not a wait in the test
        return np.clip(np.array([obs[0], -obs[4], obs[1], obs[9]]) * 8.0, -1.0, 1.0)

    overrides = [Parameter("control_period", value=0.004)]  # budget: 0.5 x 4 ms = 2 ms
    node = ros.add(policy_node, slow, name="slow", parameter_overrides=overrides)
    ros.run_episodes(node, 2, ros.add_sim(), timeout=60)
    err = capfd.readouterr().err
    assert err.count("over the latency budget of 2.00 ms") == 1
    assert node.slowest_s > 0.002


def test_bad_budget_and_ambiguous_calls_are_refused(ros):
    with pytest.raises(StartupError, match="latency_budget"):
        ros.add(policy_node, np.tanh, parameter_overrides=[Parameter("latency_budget", value=0.0)])
    with pytest.raises(TypeError):
        policy_node(np.tanh, make_act=lambda node: np.tanh)


def test_a_repeated_observation_is_answered_again_only_where_the_answer_may_be_lost(ros):
    from std_msgs.msg import Float64MultiArray

    from walker_ros import contract
    from walker_ros.cdr import StepEncoder
    from walker_ros.robot.walker_env import WalkerSim

    node = ros.add(policy_node, lambda obs: np.zeros(4, np.float32), name="repeats")
    frames = StepEncoder().encode(WalkerSim().reset(seed=0).state, contract.stamp(1))
    node.on_observation(1, frames)
    node.on_observation(1, frames)  # nobody took the first answer: it may be lost
    assert node.steps == 2

    listener = ros.add(Node, "sim_stand_in")
    listener.create_subscription(
        Float64MultiArray, contract.COMMANDS, lambda _: None, contract.COMMAND_QOS
    )
    assert ros.spin_until(lambda: node.commands.get_subscription_count() == 1)
    node.on_observation(2, frames)
    node.on_observation(2, frames)  # a resend that crossed the answer: it is on its way
    node.on_observation(2, frames)  # the next: reliable delivery may be repairing it still
    assert node.steps == 3
    node.answered_at -= node.REANSWER_AFTER  # so long unanswered: lost after all
    node.on_observation(2, frames)
    assert node.steps == 4
    node.on_observation(3, frames)
    assert node.steps == 5


def test_td3_runs_the_robust_model_unless_told_otherwise(ros, capfd):
    """The robust model is better on every row of the suite, nominal included (docs/models.md);
    the console names the file a shipped name stands for."""
    from walker_ros.nodes.policy import policy_act

    default = ros.add(PolicyNode, "td3_policy", policy_act("td3"))
    assert Path(default.get_parameter("model").value).name == "td3_robust.npz"
    nominal = [Parameter("model", value="nominal")]
    chosen = ros.add(PolicyNode, "nominal_policy", policy_act("td3"), parameter_overrides=nominal)
    assert chosen.get_parameter("model").value == "nominal"
    assert f"td3 policy from {model_path('td3', 'nominal')}" in capfd.readouterr().err
    assert cli_default_policy() == "td3"


@pytest.mark.parametrize("policy", ["lstm", "dqn", "ga"])
def test_a_nominal_learners_node_says_what_to_run_on_a_robot(ros, capfd, tmp_path, policy):
    """Their shipped models fall when commands come late: the node's console and its `model`
    parameter's description say so, and name td3_policy; a model of the user's own, not."""
    from walker_ros.deployment.models import ON_A_ROBOT, default_model
    from walker_ros.nodes.policy import policy_act

    node = ros.add(PolicyNode, f"{policy}_policy", policy_act(policy))
    described = node.describe_parameter("model").description
    assert ON_A_ROBOT[policy] in described and "td3_policy" in described
    assert ON_A_ROBOT[policy] in capfd.readouterr().err
    own = tmp_path / default_model(policy).name
    own.write_bytes(default_model(policy).read_bytes())
    mine = [Parameter("model", value=str(own))]
    ros.add(PolicyNode, f"my_{policy}_policy", policy_act(policy), parameter_overrides=mine)
    assert ON_A_ROBOT[policy] not in capfd.readouterr().err


def demo_arguments(argv: list[str]):
    import argparse

    from walker_ros.cli import demo

    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    return parser.parse_args(argv)


def cli_default_policy() -> str:
    return demo_arguments([]).policy


@pytest.mark.parametrize(
    "argv, model",
    [
        ([], None),
        (["--hardcore"], "hardcore"),
        (["--hardcore", "--model", "robust"], "robust"),
        (["--model", "nominal"], "nominal"),
        (["--policy", "qlearning", "--hardcore"], None),
        (["--policy", "random", "--hardcore"], None),
    ],
)
def test_the_demo_runs_the_hardcore_model_on_hardcore_terrain_unless_told(argv, model):
    from walker_ros.cli.demo import chosen_model

    assert chosen_model(demo_arguments(argv)) == model


def test_an_unknown_policy_or_model_name_says_which_exist(tmp_path):
    from walker_ros.deployment.policies import load_act
    from walker_ros.errors import ModelError

    with pytest.raises(ValueError, match="unknown policy 'ppo': choose from td3, lstm, qlearning"):
        load_act("ppo")
    with pytest.raises(ModelError, match=r"shipped td3 models: robust, nominal, hardcore, late\)"):
        load_act("td3", "robustt")
    with pytest.raises(ModelError, match=r"shipped qlearning models: nominal\)"):
        load_act("qlearning", str(tmp_path / "none.npz"))


@pytest.mark.parametrize(
    "policy, says",
    [
        ("ga", "not a walker_ros evolved (ga) policy"),
        ("dqn", "not a walker_ros DQN policy"),
        ("lstm", "a TD3 without memory: run it with td3_policy (--policy td3)"),
    ],
)
def test_a_policy_node_given_another_learners_file_says_so_in_one_line(policy, says):
    from walker_ros.deployment.models import model_path

    td3 = model_path("td3", "nominal")
    env = {**os.environ, "ROS_DOMAIN_ID": str(next_domain_id())}
    run = subprocess.run(
        [str(WALKER_ROS), f"{policy}_policy", "--ros-args", "-p", f"model:={td3}"],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    (line,) = run.stderr.strip().splitlines()
    assert line == f"error: {td3}: {says}"
