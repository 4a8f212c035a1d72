"""The seed paper's bucketed tabular learners for BipedalWalker-v3: Q-learning and Monte Carlo.

Both see the walker through a `Discretizer` (a handful of observation features, a few buckets
each, flattened to one integer state) and choose from `DEFAULT_ACTIONS`, a short list of fixed
4-vector torque commands. Plain numpy, no ROS and no torch; models are `.npz` files read with
`allow_pickle=False`, so loading one never runs code. Training checkpoints are models with the
training position added, RNG states as JSON text.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from walker_ros.deployment.npz import read_npz, write_npz
from walker_ros.deployment.tabular import (
    MONTE_CARLO_FORMAT,
    QLEARNING_FORMAT,
    Discretizer,
    check_actions,
    check_format,
    read_tables,
)
from walker_ros.errors import ModelError
from walker_ros.robot.walker_env import EnvUnavailable, Stopped

DEFAULT_ACTIONS = np.array(
    [
        [0.1, 0.0, -0.1, 0.1],  # 0: hold, leg 0 ahead: the safe default for unseen states
        [-0.1, 0.1, 0.1, 0.0],  # 1: hold, leg 1 ahead (the mirror image of 0)
        [0.2, 0.1, -0.2, 0.0],  # 2: firm hold, leg 0 ahead, its knee locked straight
        [-0.2, 0.0, 0.2, 0.1],  # 3: firm hold, leg 1 ahead
        [0.4, -0.3, -0.4, 0.3],  # 4: stride: leg 0 swings forward bent, leg 1 pushes straight
        [-0.4, 0.3, 0.4, -0.3],  # 5: stride the other way
        [0.2, 0.0, 0.2, 0.0],  # 6: both hips forward (catch a backward lean)
        [-0.2, 0.0, -0.2, 0.0],  # 7: both hips back (catch a forward lean)
    ],
    dtype=np.float32,
)
"""Hand-picked gait primitives (hip 0, knee 0, hip 1, knee 1). BipedalWalker turns each entry
into full motor speed in its sign with torque proportional to its size, and charges torque every
step. The holds are split-leg stances chosen because they survive 10% random actions mixed in
(weaker ones, such as 0.05 on the hips, fall after one wrong step, which makes every
epsilon-greedy episode a coin toss); a hold costs about -13 over a 1600-step episode. Action 0
comes first because argmax breaks ties toward it: a state the table knows nothing about holds."""


@dataclass
class _TabularConfig:
    """Settings both learners share; defaults train in about two minutes of one CPU core."""

    episodes: int = 1000
    """Training episodes."""
    gamma: float = 0.99
    """Discount factor: a fall 100 steps ahead still weighs about -37."""
    epsilon_start: float = 1.0
    """Exploration rate of the first episode (1.0: uniformly random actions)."""
    epsilon_end: float = 0.05
    """Floor of the exploration rate (the holds survive this much noise)."""
    epsilon_decay: float = 0.995
    """Per-episode factor: epsilon = max(epsilon_end, epsilon_start * epsilon_decay**episode),
    so the floor is reached after about 600 episodes."""
    seed: int = 0
    """Seeds the first env reset and the learner's numpy Generator."""
    max_episode_steps: int | None = 400
    """Training-only cap on episode length (None: the env's own 1600). Falls come early, so
    later steps of a standing walker teach little and cost most of the time; a capped episode
    ends as truncated, never as terminated. Evaluation always runs the env's full episodes."""
    fall_reward: float | None = None
    """Training-only reward shaping: the reward for a fall instead of the env's -100 (None keeps
    the env's). Evaluation always scores the env's own reward."""

    def epsilon(self, episode: int) -> float:
        """Exploration rate for a 0-based episode index."""
        return max(self.epsilon_end, self.epsilon_start * self.epsilon_decay**episode)


@dataclass
class QLearningConfig(_TabularConfig):
    """Q-learning settings."""

    alpha: float = 0.2
    """Learning rate of the one-step update."""
    initial_q: float = -2.0
    """Starting value of every Q entry. Pessimistic on purpose: a hold is worth about -0.8
    (its torque cost over the discount horizon), so with 0 every untried action would look
    better than holding and greedy play would keep trying them until the walker fell."""


@dataclass
class MonteCarloConfig(_TabularConfig):
    """Monte Carlo control settings: returns are averaged, so there is no learning rate."""

    first_visit: bool = True
    """Count only the first visit of a (state, action) pair in an episode (False: every one)."""


class _TabularAgent:
    """Table, action set and persistence; subclasses say how the table is learned."""

    FORMAT: ClassVar[str]
    CONFIG: ClassVar[type[_TabularConfig]]
    TABLES: ClassVar[tuple[str, ...]]

    def __init__(
        self,
        config: _TabularConfig | None = None,
        discretizer: Discretizer | None = None,
        actions: np.ndarray | None = None,
    ):
        self.config = config if config is not None else self.CONFIG()
        self.discretizer = discretizer if discretizer is not None else Discretizer()
        self.actions = check_actions(DEFAULT_ACTIONS if actions is None else actions)
        self.rng = np.random.default_rng(self.config.seed)
        self._init_tables((self.discretizer.n_states, len(self.actions)))

    def _init_tables(self, shape: tuple[int, int]) -> None:
        raise NotImplementedError

    def values(self, state: int) -> np.ndarray:
        """Action values of one state, as the greedy choice sees them."""
        raise NotImplementedError

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    def greedy_index(self, state: int) -> int:
        """Best action index of a state; ties go to the lowest index (action 0 holds)."""
        return int(np.argmax(self.values(state)))

    def explore_index(self, state: int, epsilon: float) -> int:
        """Epsilon-greedy action index, drawn from the learner's own Generator."""
        if self.rng.random() < epsilon:
            return int(self.rng.integers(self.n_actions))
        return self.greedy_index(state)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one observation (evaluation and deployment)."""
        return self.actions[self.greedy_index(self.discretizer(obs))].copy()

    def explore(self, obs: np.ndarray, epsilon: float | None = None) -> np.ndarray:
        """An epsilon-greedy action (default epsilon: the config's floor)."""
        eps = self.config.epsilon_end if epsilon is None else epsilon
        return self.actions[self.explore_index(self.discretizer(obs), eps)].copy()

    def _model_arrays(self) -> dict[str, np.ndarray]:
        return {
            "format": np.array(self.FORMAT),
            "config": np.array(json.dumps(dataclasses.asdict(self.config))),
            "discretizer": np.array(self.discretizer.to_json()),
            "actions": self.actions,
            **{name: getattr(self, name) for name in self.TABLES},
        }

    def save(self, path: str | Path) -> None:
        """Write an `.npz` atomically: a crash leaves the old file or the new one."""
        write_npz(Path(path), self._model_arrays())

    @classmethod
    def load(cls, path: str | Path) -> Any:
        """A learner rebuilt from a model file; ModelError (one line) on any bad file.

        Read with `allow_pickle=False`, so an object array in the file is an error, not code.
        """
        path = Path(path)
        return cls._from_arrays(path, read_npz(path, "model"))

    @classmethod
    def _from_arrays(cls, path: Path, arrays: dict[str, np.ndarray]) -> Any:
        check_format(path, arrays, cls.FORMAT)
        try:
            config = cls.CONFIG(**json.loads(str(arrays["config"])))
            discretizer = Discretizer.from_json(str(arrays["discretizer"]))
            agent = cls(config, discretizer, arrays["actions"])
            tables = {name: getattr(agent, name) for name in cls.TABLES}
            for name, table in read_tables(arrays, tables).items():
                setattr(agent, name, table)
        except (KeyError, TypeError, ValueError) as err:
            raise ModelError(f"{path}: model does not match {cls.__name__}: {err}") from None
        return agent

    def save_checkpoint(self, path: str | Path, env: gym.Env, episode: int, step: int) -> None:
        """The model plus where training stands, written atomically: episodes done (which
        also fixes the epsilon schedule), env steps, and the learner's and the env's numpy
        RNG states as JSON text."""
        write_npz(
            Path(path),
            {
                **self._model_arrays(),
                "episode": np.array(episode, dtype=np.int64),
                "step": np.array(step, dtype=np.int64),
                "rng": np.array(json.dumps(self.rng.bit_generator.state)),
                "env_rng": np.array(json.dumps(env.unwrapped.np_random.bit_generator.state)),
            },
        )

    def resume(self, path: str | Path, env: gym.Env) -> tuple[int, int]:
        """Take tables and RNG states from a checkpoint of this run's settings (any episode
        count) and return (episode, step); ModelError (one line) on any bad checkpoint.

        The run then goes on exactly as it would have, given an env whose episodes follow from
        its RNG alone. BipedalWalker's Box2D world also keeps state across resets, so a fresh
        env (a restarted process) gets the same terrain and start but can drift a few episodes
        later; the same env object resumes exactly."""
        path = Path(path)
        arrays = read_npz(path, "checkpoint")
        saved = self._from_arrays(path, arrays)
        changed = [
            name
            for name, value in dataclasses.asdict(saved.config).items()
            if name != "episodes" and getattr(self.config, name) != value
        ]
        if saved.discretizer != self.discretizer:
            changed.append("discretizer")
        if not np.array_equal(saved.actions, self.actions):
            changed.append("actions")
        if changed:
            raise ModelError(f"{path}: checkpoint of other settings ({', '.join(changed)})")
        try:
            counts = [arrays["episode"], arrays["step"]]
            if any(c.shape != () or c.dtype.kind not in "iu" or c < 0 for c in counts):
                raise ValueError("episode and step must be counts")
            episode, step = (int(c) for c in counts)
            self.rng.bit_generator.state = json.loads(str(arrays["rng"]))
            env.unwrapped.np_random.bit_generator.state = json.loads(str(arrays["env_rng"]))
        except (KeyError, TypeError, ValueError, OverflowError) as err:
            raise ModelError(
                f"{path}: not a usable checkpoint ({type(err).__name__}: {err})"
            ) from None
        for name in self.TABLES:
            setattr(self, name, getattr(saved, name))
        return episode, step


class QLearning(_TabularAgent):
    """Off-policy TD control: Q[s, a] moves toward r + gamma * max Q[s'] after every step."""

    FORMAT = QLEARNING_FORMAT
    CONFIG = QLearningConfig
    TABLES = ("q",)
    config: QLearningConfig

    def _init_tables(self, shape: tuple[int, int]) -> None:
        self.q = np.full(shape, self.config.initial_q, dtype=np.float64)

    def values(self, state: int) -> np.ndarray:
        return self.q[state]

    def update(
        self, state: int, action: int, reward: float, next_state: int, terminated: bool
    ) -> float:
        """One Q-learning step; returns the TD error. A time-limit cut still bootstraps."""
        bootstrap = 0.0 if terminated else self.config.gamma * float(self.q[next_state].max())
        td_error = reward + bootstrap - float(self.q[state, action])
        self.q[state, action] += self.config.alpha * td_error
        return td_error


class MonteCarlo(_TabularAgent):
    """Monte Carlo control: Q[s, a] is the average discounted return that followed (s, a)."""

    FORMAT = MONTE_CARLO_FORMAT
    CONFIG = MonteCarloConfig
    TABLES = ("returns_sum", "counts")
    config: MonteCarloConfig

    def _init_tables(self, shape: tuple[int, int]) -> None:
        self.returns_sum = np.zeros(shape, dtype=np.float64)
        self.counts = np.zeros(shape, dtype=np.int64)

    @property
    def q(self) -> np.ndarray:
        """Mean return per (state, action); 0 where nothing was stored yet."""
        out = np.zeros_like(self.returns_sum)
        return np.divide(self.returns_sum, self.counts, out=out, where=self.counts > 0)

    def values(self, state: int) -> np.ndarray:
        """Mean returns of a state's tried actions. Untried ones rank last, so greedy play
        trusts only what it has seen, and a state never seen falls back to action 0 (hold)."""
        counts = self.counts[state]
        out = np.full(len(counts), -np.inf)
        tried = counts > 0
        out[tried] = self.returns_sum[state, tried] / counts[tried]
        return out

    def update_episode(
        self, states: Sequence[int], actions: Sequence[int], rewards: Sequence[float]
    ) -> None:
        """Add one finished episode's discounted returns to the (state, action) averages."""
        gamma, g = self.config.gamma, 0.0
        returns = np.empty(len(rewards))
        for t in range(len(rewards) - 1, -1, -1):
            g = rewards[t] + gamma * g
            returns[t] = g
        s = np.asarray(states, dtype=np.int64)
        a = np.asarray(actions, dtype=np.int64)
        if self.config.first_visit:
            _, first = np.unique(s * self.n_actions + a, return_index=True)
            s, a, returns = s[first], a[first], returns[first]
        np.add.at(self.returns_sum, (s, a), returns)
        np.add.at(self.counts, (s, a), 1)


EpisodeCallback = Callable[[dict[str, Any]], None]
"""Gets {"episode", "step" (env steps so far, a resumed run's included), "epsilon", "return"
(the env's own reward), "length", "terminated", "fell"}."""


def _training_reward(reward: float, terminated: bool, config: _TabularConfig) -> float:
    """The env's reward, with a fall's -100 replaced when `fall_reward` asks for it."""
    if config.fall_reward is not None and terminated and reward == -100.0:
        return config.fall_reward
    return reward


def _reset(env: gym.Env, episode: int, seed: int) -> np.ndarray:
    """Seed the env once, on the first reset; later resets continue its RNG (which a resumed
    run takes from its checkpoint)."""
    obs, _ = env.reset(seed=seed) if episode == 0 else env.reset()
    return obs


def _outcome(total: float, length: int, terminated: bool, reward: float) -> dict[str, Any]:
    return {
        "return": total,
        "length": length,
        "terminated": bool(terminated),
        "fell": bool(terminated) and reward == -100.0,
    }


def _qlearning_episode(
    agent: QLearning, env: gym.Env, obs: np.ndarray, epsilon: float
) -> dict[str, Any]:
    """One epsilon-greedy episode, updating Q after every step."""
    cfg, disc = agent.config, agent.discretizer
    state = disc(obs)
    total, length = 0.0, 0
    while True:
        action = agent.explore_index(state, epsilon)
        obs, reward, terminated, truncated, _ = env.step(agent.actions[action])
        next_state = disc(obs)
        shaped = _training_reward(float(reward), terminated, cfg)
        agent.update(state, action, shaped, next_state, terminated)
        state = next_state
        total += float(reward)
        length += 1
        if terminated or truncated or length == cfg.max_episode_steps:
            return _outcome(total, length, terminated, float(reward))


def _monte_carlo_episode(
    agent: MonteCarlo, env: gym.Env, obs: np.ndarray, epsilon: float
) -> dict[str, Any]:
    """One epsilon-greedy episode, then its returns join the averages."""
    cfg, disc = agent.config, agent.discretizer
    states: list[int] = []
    chosen: list[int] = []
    rewards: list[float] = []
    total = 0.0
    while True:
        state = disc(obs)
        action = agent.explore_index(state, epsilon)
        obs, reward, terminated, truncated, _ = env.step(agent.actions[action])
        states.append(state)
        chosen.append(action)
        rewards.append(_training_reward(float(reward), terminated, cfg))
        total += float(reward)
        if terminated or truncated or len(rewards) == cfg.max_episode_steps:
            break
    agent.update_episode(states, chosen, rewards)
    return _outcome(total, len(rewards), terminated, float(reward))


StopCheck = Callable[[], bool]
"""Asked before every episode; True ends training there (after a checkpoint)."""


def _train(
    agent: Any,
    env: gym.Env,
    play: Callable[[Any, gym.Env, np.ndarray, float], dict[str, Any]],
    on_episode: EpisodeCallback | None,
    *,
    checkpoint: str | Path | None = None,
    checkpoint_interval: int = 50,
    should_stop: StopCheck = lambda: False,
    log: Callable[[str], None] = print,
) -> Any:
    """The episode loop of both learners. With `checkpoint`, training resumes from that file
    when it exists and rewrites it every `checkpoint_interval` episodes and when it ends, a
    stop or a lost env (`Stopped`, `EnvUnavailable`: the episode in progress is not counted,
    though Q-learning keeps the updates it made; the latter raised after the checkpoint)
    included."""
    if checkpoint_interval < 1:
        raise ValueError("checkpoint_interval must be at least 1 episode")
    cfg = agent.config
    episode, step = 0, 0
    if checkpoint is not None and Path(checkpoint).exists():
        episode, step = agent.resume(checkpoint, env)
        log(f"resumed from {checkpoint} at step {step}, episode {episode}")
    lost: EnvUnavailable | None = None
    try:
        while episode < cfg.episodes and not should_stop():
            epsilon = cfg.epsilon(episode)
            info = play(agent, env, _reset(env, episode, cfg.seed), epsilon)
            step += info["length"]
            if on_episode is not None:
                on_episode({"episode": episode, "step": step, "epsilon": epsilon, **info})
            episode += 1
            if checkpoint is not None and episode % checkpoint_interval == 0:
                agent.save_checkpoint(checkpoint, env, episode, step)
    except Stopped:
        pass
    except EnvUnavailable as err:
        log(f"episode {episode}: {err}; training ends with a checkpoint")
        lost = err
    if checkpoint is not None:
        agent.save_checkpoint(checkpoint, env, episode, step)
    if lost is not None:
        raise lost
    return agent


def train_qlearning(
    env: gym.Env,
    config: QLearningConfig | None = None,
    on_episode: EpisodeCallback | None = None,
    *,
    discretizer: Discretizer | None = None,
    actions: np.ndarray | None = None,
    **training: Any,
) -> QLearning:
    """Train Q-learning online for `config.episodes` epsilon-greedy episodes of `env`;
    `training` (checkpoint, checkpoint_interval, should_stop, log) as `_train` takes it."""
    agent = QLearning(config, discretizer, actions)
    return _train(agent, env, _qlearning_episode, on_episode, **training)


def train_monte_carlo(
    env: gym.Env,
    config: MonteCarloConfig | None = None,
    on_episode: EpisodeCallback | None = None,
    *,
    discretizer: Discretizer | None = None,
    actions: np.ndarray | None = None,
    **training: Any,
) -> MonteCarlo:
    """Train Monte Carlo control for `config.episodes` epsilon-greedy episodes of `env`;
    `training` as train_qlearning's.

    Episode 0 with epsilon_start 1.0 is the paper's random exploration; each finished episode
    adds its returns to the averages, and the policy is greedy on them from then on.
    """
    agent = MonteCarlo(config, discretizer, actions)
    return _train(agent, env, _monte_carlo_episode, on_episode, **training)
