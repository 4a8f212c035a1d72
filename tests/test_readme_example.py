"""A policy tested on the walker_ros sim, in-process: `pip install walker_ros`, then pytest."""

import numpy as np
import pytest

from walker_ros import policy_node


def lean(obs: np.ndarray) -> np.ndarray:
    """Hips and knees against the hull's pitch: stands a moment, then falls."""
    return np.clip(np.array([obs[0], -obs[4], obs[1], obs[9]]) * 8.0, -1.0, 1.0)


def test_my_policy_on_the_sim(ros):
    result = ros.run_episodes(lean, episodes=3, sim=ros.add_sim(seed=0), timeout=60)
    assert result.summary()["episodes"] == 3
    assert result.outcomes == ["fell", "fell", "fell"]


@pytest.mark.walker_sim(seed=4, **{"perturb.command_delay": 1})
def test_my_policy_node_on_a_late_robot(ros, walker_sim):
    node = ros.add(policy_node, lean, name="lean")
    result = ros.run_episodes(node, episodes=1, sim=walker_sim, timeout=60)
    assert result.returns[0] < 0
    assert node.steps >= result.steps[0]  # one answer per observation
