"""unfallen_replay: the replay buffer takes every episode that fell and a share of the others,
each episode whole and in order."""

from __future__ import annotations

from functools import partial

import numpy as np
import pytest

from walker_ros.learning.common.logs import read_csv
from walker_ros.learning.td3.td3 import TD3Config
from walker_ros.learning.td3.training import FallsFirst, TrainConfig, train_td3
from walker_ros.robot.walker_env import FALL_REWARD, make_env


def chunk_columns(first_row: int, n: int) -> tuple[np.ndarray, ...]:
    """obs, actions, rewards, next_obs, terminated whose obs is the row's number."""
    rows = np.arange(first_row, first_row + n, dtype=np.float32)[:, None]
    return rows, np.zeros((n, 4)), np.ones(n), rows + 0.5, np.zeros(n, dtype=bool)


def test_an_episode_waits_for_its_end_and_one_that_fell_is_kept_whole_in_order():
    falls = FallsFirst(0.0, seed=0, episode=0)
    # two envs in turn: env 0 falls at its third transition, env 1 finishes at its fourth
    assert falls.kept(chunk_columns(0, 4), [0, 1, 0, 1], ["", "", "", ""]) == []
    (episode,) = falls.kept(chunk_columns(4, 3), [0, 1, 1], ["fell", "", "finished"])
    obs, _, _, next_obs, _ = episode
    np.testing.assert_array_equal(obs[:, 0], [0, 2, 4])
    np.testing.assert_array_equal(next_obs[:, 0], [0.5, 2.5, 4.5])
    assert falls.held == {}


def test_every_episode_is_kept_at_share_1_and_about_that_share_below():
    every = FallsFirst(1.0, seed=0, episode=0)
    kept = every.kept(chunk_columns(0, 3), [0, 1, 0], ["finished", "time_limit", "fell"])
    assert [e[0][:, 0].tolist() for e in kept] == [[0], [1], [2]]
    one_in_five = FallsFirst(0.2, seed=0, episode=0)
    kept = one_in_five.kept(chunk_columns(0, 1000), [0] * 1000, ["finished"] * 1000)
    assert 150 <= len(kept) <= 250  # binomial(1000, 0.2): 200 +- 13


@pytest.mark.slow
def test_a_run_that_keeps_no_unfallen_episode_learns_from_its_falls_alone(tmp_path):
    cfg = TrainConfig(total_steps=600, out_dir=str(tmp_path), eval_interval=0, unfallen_replay=0.0)
    tiny = TD3Config(hidden=(16, 16), batch_size=16, learning_starts=100)
    short_episodes = partial(make_env, max_episode_steps=60)  # collected in a worker process
    agent = train_td3(short_episodes, cfg, tiny, lambda _: None)
    episodes = read_csv(tmp_path / "episodes.csv")
    outcomes = {row["outcome"] for row in episodes}
    assert {"fell", "time_limit"} <= outcomes, outcomes  # both kinds, or the test proves nothing
    fell = [int(row["length"]) for row in episodes if row["outcome"] == "fell"]
    assert agent.buffer.size == sum(fell)
    terminal = agent.buffer.terminated[: agent.buffer.size, 0] == 1.0
    assert terminal.sum() == len(fell)
    np.testing.assert_array_equal(
        agent.buffer.rewards[: agent.buffer.size, 0][terminal], FALL_REWARD
    )
    assert agent.updates == 600 - tiny.learning_starts  # one per decision collected
