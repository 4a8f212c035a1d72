"""Tabular learners: bucketing, the two update rules, seeding, resume and safe model files."""

import json
import pickle

import gymnasium as gym
import numpy as np
import pytest

from walker_ros.errors import ModelError
from walker_ros.learning.tabular.tabular import (
    DEFAULT_ACTIONS,
    Discretizer,
    MonteCarlo,
    MonteCarloConfig,
    QLearning,
    QLearningConfig,
    train_monte_carlo,
    train_qlearning,
)

TINY = Discretizer(features=(0, 8), edges=((0.0,), (0.5,)))  # 4 states
TWO_ACTIONS = np.array([[0.1, 0.0, -0.1, 0.0], [-0.1, 0.0, 0.1, 0.0]], dtype=np.float32)


class FakeWalker(gym.Env):
    """Falls (-100) after `fall_after` steps; obs[0] walks upward so states change."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (24,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)

    def __init__(self, fall_after: int = 5):
        self.fall_after = fall_after
        self.reset_seeds: list[int | None] = []
        self.t = 0

    def _obs(self) -> np.ndarray:
        obs = np.zeros(24, dtype=np.float32)
        obs[0] = self.t - 2.5
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.reset_seeds.append(seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        fell = self.t >= self.fall_after
        return self._obs(), -100.0 if fell else 1.0, fell, False, {}


def random_obs(n: int, seed: int = 0) -> np.ndarray:
    obs = np.random.default_rng(seed).uniform(-2.0, 2.0, (n, 24)).astype(np.float32)
    obs[:, [8, 13]] = obs[:, [8, 13]] > 0  # contacts are 0 or 1
    return obs


# Discretizer


def test_discretizer_is_mixed_radix_over_buckets():
    assert TINY.n_states == 4
    obs = np.zeros(24)
    for angle, contact, expected in ((-1.0, 0.0, 0), (-1.0, 1.0, 1), (1.0, 0.0, 2), (1.0, 1.0, 3)):
        obs[0], obs[8] = angle, contact
        assert TINY(obs) == expected
    obs[0], obs[8] = 0.0, 0.5  # an edge value belongs to the bucket above it
    assert TINY(obs) == 3


def test_default_discretizer_range_and_determinism():
    disc = Discretizer()
    assert disc.n_states == int(np.prod(disc.sizes)) <= 10_000
    assert disc(np.full(24, -np.inf)) == 0
    assert disc(np.full(24, np.inf)) == disc.n_states - 1
    observations = random_obs(2000)
    states = [disc(o) for o in observations]
    assert all(0 <= s < disc.n_states for s in states)
    assert states == [disc(o.copy()) for o in observations]
    assert len(set(states)) > 100  # the features really split the space


def test_discretizer_rejects_bad_edges():
    with pytest.raises(ValueError):
        Discretizer(features=(0,), edges=((0.5, 0.1),))
    with pytest.raises(ValueError):
        Discretizer(features=(24,), edges=((0.0,),))
    with pytest.raises(ValueError):
        Discretizer(features=(0, 1), edges=((0.0,),))


def test_discretizer_json_round_trip():
    disc = Discretizer()
    assert Discretizer.from_json(disc.to_json()) == disc


def test_default_actions_are_in_range():
    assert DEFAULT_ACTIONS.shape[1] == 4 and len(DEFAULT_ACTIONS) >= 2
    assert np.all(np.abs(DEFAULT_ACTIONS) <= 1.0)


# Update rules


def test_q_update_on_a_hand_built_transition():
    agent = QLearning(QLearningConfig(alpha=0.5, gamma=0.9, initial_q=0.0), TINY, TWO_ACTIONS)
    agent.q[0, 0] = 2.0
    agent.q[1] = [1.0, 3.0]
    td = agent.update(0, 0, reward=1.0, next_state=1, terminated=False)
    assert td == pytest.approx(1.0 + 0.9 * 3.0 - 2.0)
    assert agent.q[0, 0] == pytest.approx(2.0 + 0.5 * 1.7)
    agent.update(0, 0, reward=1.0, next_state=1, terminated=True)  # no bootstrap at a fall
    assert agent.q[0, 0] == pytest.approx(2.85 + 0.5 * (1.0 - 2.85))
    assert agent.q[1].tolist() == [1.0, 3.0]


def test_q_initial_value_and_greedy_ties():
    agent = QLearning(QLearningConfig(initial_q=-2.0), TINY, TWO_ACTIONS)
    assert np.all(agent.q == -2.0)
    assert agent.greedy_index(3) == 0  # ties go to action 0, the hold
    agent.q[3, 1] = -1.0
    assert agent.greedy_index(3) == 1


@pytest.mark.parametrize("first_visit, expected", [(True, 3.0), (False, 3.5)])
def test_mc_averages_discounted_returns(first_visit, expected):
    agent = MonteCarlo(MonteCarloConfig(gamma=0.5, first_visit=first_visit), TINY, TWO_ACTIONS)
    # returns: G2 = 4, G1 = 2 + 0.5 * 4 = 4, G0 = 1 + 0.5 * 4 = 3; (0, 0) is visited twice
    agent.update_episode([0, 1, 0], [0, 0, 0], [1.0, 2.0, 4.0])
    assert agent.q[0, 0] == pytest.approx(expected)
    assert agent.q[1, 0] == pytest.approx(4.0)
    assert agent.counts[0, 0] == (1 if first_visit else 2)
    agent.update_episode([0], [0], [5.0])  # a second episode joins the average
    sums = (3.0 if first_visit else 7.0) + 5.0
    assert agent.q[0, 0] == pytest.approx(sums / agent.counts[0, 0])


def test_mc_greedy_trusts_only_tried_actions():
    agent = MonteCarlo(MonteCarloConfig(), TINY, TWO_ACTIONS)
    assert agent.greedy_index(2) == 0  # never seen: hold
    agent.update_episode([2], [1], [-5.0])
    assert agent.greedy_index(2) == 1  # the only tried action, though its return is negative
    agent.update_episode([2], [0], [-1.0])
    assert agent.greedy_index(2) == 0


def test_act_is_greedy_and_explore_explores():
    agent = QLearning(QLearningConfig(initial_q=0.0), TINY, TWO_ACTIONS)
    obs = np.zeros(24, dtype=np.float32)
    agent.q[TINY(obs), 1] = 1.0
    assert np.array_equal(agent.act(obs), TWO_ACTIONS[1])
    assert agent.act(obs).dtype == np.float32
    explored = {tuple(agent.explore(obs, epsilon=1.0)) for _ in range(50)}
    assert explored == {tuple(a) for a in TWO_ACTIONS}
    assert {tuple(agent.explore(obs, epsilon=0.0)) for _ in range(10)} == {tuple(TWO_ACTIONS[1])}


# Training loops


@pytest.mark.parametrize(
    "train, config", [(train_qlearning, QLearningConfig), (train_monte_carlo, MonteCarloConfig)]
)
def test_training_seeds_once_and_reports_episodes(train, config):
    env = FakeWalker(fall_after=5)
    episodes = []
    train(env, config(episodes=4, seed=11), on_episode=episodes.append)
    assert env.reset_seeds == [11, None, None, None]
    assert [e["episode"] for e in episodes] == [0, 1, 2, 3]
    assert all(e["length"] == 5 and e["terminated"] for e in episodes)
    assert all(e["return"] == pytest.approx(4.0 - 100.0) for e in episodes)


def test_max_episode_steps_caps_training_only_as_truncation():
    env = FakeWalker(fall_after=100)
    episodes = []
    cfg = QLearningConfig(episodes=2, max_episode_steps=7, alpha=1.0, gamma=0.0, initial_q=0.0)
    train_qlearning(env, cfg, on_episode=episodes.append, discretizer=TINY, actions=TWO_ACTIONS)
    assert [e["length"] for e in episodes] == [7, 7]
    assert not any(e["terminated"] for e in episodes)


def test_fall_reward_shapes_training_but_not_the_reported_return():
    cfg = QLearningConfig(
        episodes=1, alpha=1.0, gamma=0.0, initial_q=0.0, fall_reward=-500.0, epsilon_start=0.0
    )
    cfg.epsilon_end = 0.0  # greedy: action 0 every step
    episodes = []
    env = FakeWalker(fall_after=5)
    agent = train_qlearning(env, cfg, episodes.append, discretizer=TINY, actions=TWO_ACTIONS)
    assert episodes[0]["return"] == pytest.approx(4.0 - 100.0)  # the env's own reward
    last_state = TINY(np.array([3.5 - 1.0] + [0.0] * 23))  # obs before the falling step
    assert agent.q[last_state, 0] == pytest.approx(-500.0)


def short_walker_run(kind: str, seed: int):
    env = gym.make("BipedalWalker-v3")
    if kind == "q":
        agent = train_qlearning(env, QLearningConfig(episodes=3, max_episode_steps=60, seed=seed))
        table = agent.q
    else:
        cfg = MonteCarloConfig(episodes=3, max_episode_steps=60, seed=seed)
        agent = train_monte_carlo(env, cfg)
        table = agent.returns_sum
    env.close()
    return agent, table.copy()


@pytest.mark.parametrize("kind", ["q", "mc"])
def test_same_seed_same_table_and_actions(kind):
    first, table = short_walker_run(kind, seed=5)
    again, table_again = short_walker_run(kind, seed=5)
    _, table_other = short_walker_run(kind, seed=6)
    assert np.array_equal(table, table_again)
    assert not np.array_equal(table, table_other)
    observations = random_obs(200, seed=1)
    assert all(np.array_equal(first.act(o), again.act(o)) for o in observations)


# Checkpoints and resume


class RandomWalker(FakeWalker):
    """A FakeWalker whose fall step each reset draws from its RNG, so episodes depend on it."""

    def reset(self, *, seed=None, options=None):
        result = super().reset(seed=seed, options=options)
        self.fall_after = int(self.np_random.integers(2, 9))
        return result


LEARNERS = [(train_qlearning, QLearningConfig), (train_monte_carlo, MonteCarloConfig)]


def resumable(train, config, path, on_episode=None, env=None, **options):
    """Ten episodes of a fresh RandomWalker (unless given), checkpointed every 3 to `path`."""
    options.setdefault("log", lambda message: None)
    cfg = config(episodes=10, seed=3, epsilon_decay=0.8)
    env = env or RandomWalker()
    return train(
        env,
        cfg,
        on_episode,
        discretizer=TINY,
        actions=TWO_ACTIONS,
        checkpoint=path,
        checkpoint_interval=3,
        **options,
    )


@pytest.mark.parametrize("train, config", LEARNERS)
def test_interrupted_training_resumes_to_the_uninterrupted_table(tmp_path, train, config):
    whole_log = []
    whole = resumable(train, config, tmp_path / "whole.npz", whole_log.append)
    path, log, messages = tmp_path / "parts.npz", [], []

    def crash_in_episode_4(info):
        log.append(info)
        if info["episode"] == 4:
            raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        resumable(train, config, path, crash_in_episode_4)
    del log[3:]  # the checkpoint after 3 episodes survives; episodes 3 and 4 run again
    env = RandomWalker()
    resumable(
        train, config, path, log.append, env, should_stop=lambda: len(log) == 7, log=messages.append
    )
    assert env.reset_seeds == [None] * 4  # the env's RNG came from the checkpoint
    parts = resumable(train, config, path, log.append, log=messages.append)
    assert messages == [
        f"resumed from {path} at step {whole_log[2]['step']}, episode 3",
        f"resumed from {path} at step {whole_log[6]['step']}, episode 7",
    ]
    assert log == whole_log  # each episode once, with the same length, return and epsilon
    for name in type(whole).TABLES:
        assert np.array_equal(getattr(parts, name), getattr(whole, name))
    assert parts.rng.random() == whole.rng.random()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["parts.npz", "whole.npz"]  # no tmp


# Model files


def trained(kind: str):
    """A learner whose tables are filled with distinct values, so a round trip shows."""
    rng = np.random.default_rng(0)
    if kind == "q":
        agent = QLearning(QLearningConfig(alpha=0.3, seed=4))
        agent.q = rng.normal(size=agent.q.shape)
    else:
        agent = MonteCarlo(MonteCarloConfig(first_visit=False, seed=4))
        agent.counts = rng.integers(0, 5, size=agent.counts.shape)
        agent.returns_sum = rng.normal(size=agent.returns_sum.shape) * agent.counts
    return agent


@pytest.mark.parametrize("kind, cls", [("q", QLearning), ("mc", MonteCarlo)])
def test_save_load_round_trip(tmp_path, kind, cls):
    agent = trained(kind)
    path = tmp_path / "sub" / "model.npz"
    agent.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["model.npz"]  # no tmp file left
    loaded = cls.load(path)
    assert loaded.config == agent.config
    assert loaded.discretizer == agent.discretizer
    assert np.array_equal(loaded.actions, agent.actions)
    for name in cls.TABLES:
        assert np.array_equal(getattr(loaded, name), getattr(agent, name))
    for obs in random_obs(200, seed=2):
        assert np.array_equal(loaded.act(obs), agent.act(obs))


def test_save_replaces_an_existing_file(tmp_path):
    path = tmp_path / "model.npz"
    trained("q").save(path)
    fresh = QLearning()
    fresh.save(path)
    assert np.array_equal(QLearning.load(path).q, fresh.q)


def test_failed_save_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "model.npz"
    old = trained("q")
    old.save(path)

    def crash_halfway(file, **arrays):
        file.write(b"PK half an archive")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", crash_halfway)
    with pytest.raises(OSError):
        QLearning().save(path)
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["model.npz"]
    assert np.array_equal(QLearning.load(path).q, old.q)


def one_line_model_error(load, path) -> str:
    with pytest.raises(ModelError) as info:
        load(path)
    message = str(info.value)
    assert message and "\n" not in message
    return message


def test_missing_file(tmp_path):
    assert "not found" in one_line_model_error(QLearning.load, tmp_path / "none.npz")


def test_corrupt_files(tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive at all")
    one_line_model_error(QLearning.load, garbage)
    good = tmp_path / "good.npz"
    trained("q").save(good)
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    one_line_model_error(QLearning.load, truncated)
    plain_npy = tmp_path / "plain.npy"
    np.save(plain_npy, np.zeros(3))
    one_line_model_error(QLearning.load, plain_npy)


def test_mismatched_files(tmp_path):
    q_path, mc_path = tmp_path / "q.npz", tmp_path / "mc.npz"
    trained("q").save(q_path)
    trained("mc").save(mc_path)
    assert "not a" in one_line_model_error(MonteCarlo.load, q_path)
    assert "not a" in one_line_model_error(QLearning.load, mc_path)

    with np.load(q_path) as data:
        fields = dict(data)
    cases = {
        "wrong_shape": {"q": np.zeros((3, 3))},
        "bad_config": {"config": np.array('{"no_such_field": 1}')},
        "bad_discretizer": {"discretizer": np.array('{"features": [0]}')},
        "nan_table": {"q": np.full(fields["q"].shape, np.nan)},
        "no_table": {"q": None},
        "format_not_text": {"format": np.array(1)},
    }
    for name, change in cases.items():
        broken = {**fields, **change}
        broken = {k: v for k, v in broken.items() if v is not None}
        path = tmp_path / f"{name}.npz"
        np.savez(path, **broken)
        one_line_model_error(QLearning.load, path)


UNPICKLED = []


def _record_unpickling():
    UNPICKLED.append(True)
    return "unpickled"


class Payload:
    """Unpickling this runs _record_unpickling: a stand-in for code in a hostile file."""

    def __reduce__(self):
        return (_record_unpickling, ())


def test_loading_never_unpickles(tmp_path):
    good = tmp_path / "good.npz"
    trained("q").save(good)
    with np.load(good) as data:
        fields = dict(data)
    hostile = tmp_path / "hostile.npz"
    np.savez(hostile, **{**fields, "config": np.array([Payload()], dtype=object)})
    assert pickle.loads(pickle.dumps(Payload())) == "unpickled" and UNPICKLED  # the bait works
    UNPICKLED.clear()
    one_line_model_error(QLearning.load, hostile)
    assert UNPICKLED == []


def test_a_bad_checkpoint_is_a_one_line_model_error(tmp_path):
    good = tmp_path / "good.npz"
    resumable(train_qlearning, QLearningConfig, good)
    with np.load(good) as data:
        fields = dict(data)
    other_seed = {**json.loads(str(fields["config"])), "seed": 4}
    cases = {
        "bad_rng_json": {"rng": np.array("{not json")},
        "wrong_rng": {"rng": np.array('{"bit_generator": "MT19937", "state": {}}')},
        "no_env_rng": {"env_rng": None},
        "negative_episode": {"episode": np.array(-1)},
        "fractional_step": {"step": np.array(2.5)},
        "other_seed": {"config": np.array(json.dumps(other_seed))},
        "pickled_rng": {"rng": np.array([Payload()], dtype=object)},
    }
    for name, change in cases.items():
        broken = {k: v for k, v in {**fields, **change}.items() if v is not None}
        np.savez(tmp_path / f"{name}.npz", **broken)
    (tmp_path / "garbage.npz").write_bytes(b"this is not a zip archive at all")
    (tmp_path / "truncated.npz").write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    resumable(train_monte_carlo, MonteCarloConfig, tmp_path / "mc.npz")

    def resume(path):
        resumable(train_qlearning, QLearningConfig, path)

    UNPICKLED.clear()
    for name in [*cases, "garbage", "truncated", "mc"]:
        one_line_model_error(resume, tmp_path / f"{name}.npz")
    assert UNPICKLED == []
    assert "other settings (seed)" in one_line_model_error(resume, tmp_path / "other_seed.npz")
