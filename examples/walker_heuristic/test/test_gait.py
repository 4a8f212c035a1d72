"""The gait on the walker_ros sim, in-process, with the walker_ros pytest plugin's `ros`."""

import pytest
from rclpy.parameter import Parameter
from walker_heuristic.gait import HeuristicGait, make_act

from walker_ros import policy_node
from walker_ros.evaluation.evaluate import evaluate


def test_the_gait_walks_on_the_sim(ros):
    node = ros.add(policy_node, make_act=make_act, name="heuristic_policy")
    result = ros.run_episodes(node, episodes=2, sim=ros.add_sim(seed=0), timeout=120)
    assert result.summary()["mean"] > 100  # walks forward (a fall costs 100 at once)


def test_the_speed_parameter_is_read(ros):
    overrides = [Parameter("speed", value=0.2)]
    node = ros.add(policy_node, make_act=make_act, parameter_overrides=overrides)
    assert node.act.speed == 0.2


@pytest.mark.parametrize("seed", [0, 1])
def test_same_returns_as_in_process(ros, seed):
    through_ros = ros.run_episodes(HeuristicGait(), 1, ros.add_sim(seed=seed), timeout=120)
    assert through_ros.returns == evaluate(HeuristicGait(), 1, seed=seed).returns
