"""Exported transitions replayed through Gymnasium: the same observations and rewards step by
step, on one machine (two paths to one rollout)."""

from __future__ import annotations

import numpy as np
import pytest

from walker_ros.bags import Transitions
from walker_ros.robot.walker_env import make_env


def replay(result: Transitions, seed: int) -> list[tuple[bool, bool]]:
    """Step a fresh env from `seed` with the exported actions, checking each transition
    (episodes in a row: the next reset draws on); returns each episode end's (terminated,
    truncated), as `bags.OUTCOME_TERMINATES` maps the bag's outcomes."""
    env = make_env()
    obs, _ = env.reset(seed=seed)
    ends = []
    for k in range(len(result)):
        np.testing.assert_allclose(result.obs[k], obs, atol=1e-5, rtol=0, err_msg=f"step {k}")
        obs, reward, terminated, truncated, _ = env.step(result.action[k])
        np.testing.assert_allclose(result.next_obs[k], obs, atol=1e-5, rtol=0)
        assert result.reward[k] == pytest.approx(reward, abs=1e-9)
        assert (result.terminated[k], result.truncated[k]) == (terminated, truncated)
        if terminated or truncated:
            ends.append((terminated, truncated))
            obs, _ = env.reset()
    return ends
