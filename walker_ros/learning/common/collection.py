"""Experience for TD3: envs, exploration and episode bookkeeping, run in the learner's process
(`InlineCollector`) or in a worker process beside it (`WorkerCollector`), so that one core
steps the env while the other updates the networks.

The worker is deterministic: each chunk of `n` steps is collected with the actor as it was
when the chunk was asked for, and the learner adds the chunk to its buffer before it asks for
the next, so a run is a function of its seed (the actor acts `n` updates late).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from walker_ros.learning.common.worker import Worker
from walker_ros.robot.action_repeat import ActionRepeat
from walker_ros.robot.command_history import HistoryObservation
from walker_ros.robot.memory import MemoryObservation
from walker_ros.robot.perturbations import Conditions, PerturbedEnv
from walker_ros.robot.walker_env import FALL_REWARD, Stopped, make_env

Actor = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class EnvSpec:
    """A picklable recipe for the training env (what a worker process builds)."""

    hardcore: bool = False
    conditions: dict[str, str] = field(default_factory=dict)
    command_history: int = 0
    action_repeat: int = 1
    memory: int = 0

    def __call__(self) -> gym.Env:
        conditions = Conditions.parse(self.conditions)
        env = (
            make_env(self.hardcore)
            if conditions.nominal
            else PerturbedEnv(conditions, self.hardcore)
        )
        if self.action_repeat > 1:  # inside the history: it records one command per decision
            env = ActionRepeat(env, self.action_repeat)
        if self.memory:  # the window holds one (observation, command) pair per decision
            env = MemoryObservation(env, self.memory)
        return HistoryObservation(env, self.command_history) if self.command_history else env


@dataclass(frozen=True)
class Exploration:
    """How the collector picks actions: uniform at first, then the actor plus Gaussian noise."""

    act_dim: int
    noise: float = 0.1
    random_steps: int = 10_000
    curriculum_steps: int = 0
    """PerturbedEnv-style envs widen their conditions from nominal over this many steps."""
    curriculum_start: int = 0
    """...after this many steps at the curriculum's start (nominal, the terrain's span)."""


@dataclass
class Chunk:
    """Consecutive transitions, in the order they happened, and the episodes they ended."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    outcomes: list[str]
    """'fell', 'finished', 'time_limit' for a transition that ended its episode, else ''."""
    env_ids: np.ndarray
    """The index of the env each transition came from."""
    episodes: list[dict] = field(default_factory=list)
    """One {'episode', 'step', 'return', 'length', 'outcome'} per episode ended here."""

    def __len__(self) -> int:
        return len(self.rewards)


def step_outcome(terminated: bool, reward: float, info: dict) -> str:
    """The env's own 'outcome' (RosWalkerEnv, PerturbedEnv) or the reward's reading of it."""
    if info.get("outcome"):
        return info["outcome"]
    if not terminated:
        return "time_limit"
    return "fell" if reward == FALL_REWARD else "finished"


def step_all(envs: Sequence[gym.Env], actions: list[np.ndarray]) -> list[tuple]:
    """One step of every env. Envs with send/receive (RosWalkerEnv) get all commands first,
    so sims in other processes step in parallel, as a vector env."""
    if all(hasattr(env, "send") for env in envs):
        for env, action in zip(envs, actions):
            env.send(action)
        return [env.receive() for env in envs]
    return [env.step(action) for env, action in zip(envs, actions)]


class Collector:
    """Steps its envs in turn from global step `step` and episode `episode` on.

    The first reset of env i uses seed + episode + i (a resumed run cannot restore an env's
    RNG), later resets continue the env's own RNG; exploration noise comes from its own RNG,
    seeded the same way."""

    def __init__(
        self, envs: Sequence[gym.Env], exploration: Exploration, seed: int, step: int, episode: int
    ):
        self.envs = list(envs)
        self.exploration = exploration
        self.step, self.episode = step, episode
        self.rng = np.random.default_rng([seed, episode])
        self.curriculum = [e.unwrapped for e in self.envs if hasattr(e.unwrapped, "set_difficulty")]
        self._set_difficulty()
        self.obs = [e.reset(seed=seed + episode + i)[0] for i, e in enumerate(self.envs)]
        self.returns = [0.0] * len(self.envs)
        self.lengths = [0] * len(self.envs)

    def _set_difficulty(self) -> None:
        steps, start = self.exploration.curriculum_steps, self.exploration.curriculum_start
        for env in self.curriculum if steps else ():
            env.set_difficulty(min(1.0, max(0.0, self.step - start) / steps))

    def _action(self, actor: Actor | None, obs: np.ndarray) -> np.ndarray:
        e = self.exploration
        if self.step < e.random_steps:
            return self.rng.uniform(-1.0, 1.0, e.act_dim).astype(np.float32)
        noise = self.rng.normal(0.0, e.noise, e.act_dim)
        return np.clip(actor(obs) + noise, -1.0, 1.0).astype(np.float32)

    def collect(self, actor: Actor, n: int) -> Chunk:
        """At least `n` transitions (whole rounds over the envs) acted by `actor` (at random
        for the first `random_steps`)."""
        rows: list[tuple] = []
        episodes: list[dict] = []
        while len(rows) < n:
            self._set_difficulty()
            actions = [self._action(actor, o) for o in self.obs]
            for i, (next_obs, reward, terminated, truncated, info) in enumerate(
                step_all(self.envs, actions)
            ):
                self.step += 1
                self.returns[i] += float(reward)
                self.lengths[i] += 1
                done = terminated or truncated
                outcome = step_outcome(terminated, float(reward), info) if done else ""
                rows.append(
                    (self.obs[i], actions[i], float(reward), next_obs, terminated, outcome, i)
                )
                self.obs[i] = next_obs
                if done:
                    episodes.append(
                        {
                            "episode": self.episode,
                            "step": self.step,
                            "return": round(self.returns[i], 3),
                            "length": self.lengths[i],
                            "outcome": outcome,
                        }
                    )
                    self.episode += 1
                    self.obs[i], _ = self.envs[i].reset()
                    self.returns[i], self.lengths[i] = 0.0, 0
        obs, actions, rewards, next_obs, terminated, outcomes, env_ids = zip(*rows)
        return Chunk(
            np.asarray(obs, dtype=np.float32),
            np.asarray(actions, dtype=np.float32),
            np.asarray(rewards, dtype=np.float32),
            np.asarray(next_obs, dtype=np.float32),
            np.asarray(terminated, dtype=bool),
            list(outcomes),
            np.asarray(env_ids, dtype=np.int64),
            episodes,
        )

    def close(self) -> None:
        for env in self.envs:
            env.close()


class InlineCollector:
    """Collects in this process when asked for the result: the actor acts up to date."""

    def __init__(self, envs: Sequence[gym.Env], exploration: Exploration, seed, step, episode):
        self.collector = Collector(envs, exploration, seed, step, episode)
        self._request: tuple[Actor, int] | None = None

    def request(self, actor: Actor, n: int) -> None:
        """`actor` acts when the result is asked for (pass one that follows the learner)."""
        self._request = (actor, n)

    def result(self, should_stop: Callable[[], bool] = lambda: False) -> Chunk | None:
        """The chunk asked for; None when a stop came while an env waited (`Stopped`)."""
        actor, n = self._request
        try:
            return self.collector.collect(actor, n)
        except Stopped:
            return None

    def close(self) -> None:
        self.collector.close()


class _CollectRequests:
    """The worker process's side: answers (actor, n) with a Chunk."""

    def __init__(self, make: Callable[[], gym.Env], envs: int, *args):
        self.collector = Collector([make() for _ in range(envs)], *args)

    def __call__(self, request: tuple[Actor, int]) -> Chunk:
        actor, n = request
        return self.collector.collect(actor, n)

    def close(self) -> None:
        self.collector.close()


class WorkerCollector:
    """Collects in a worker process while the learner updates: `request` sends it the actor
    as it is now (evaluated at once, unlike InlineCollector) and returns at once."""

    def __init__(self, make: Callable[[], gym.Env], envs: int, exploration, seed, step, episode):
        args = (make, envs, exploration, seed, step, episode)
        self.worker = Worker("walker_ros-collector", _CollectRequests, *args)
        self.pending = False

    def request(self, actor: Actor, n: int) -> None:
        """Start collecting `n` steps with `actor` (picklable: a snapshot, e.g. NumpyActor)."""
        self.worker.send((actor, n))
        self.pending = True

    def result(self, should_stop: Callable[[], bool] = lambda: False) -> Chunk | None:
        """The chunk asked for; None when should_stop() turns true while waiting for it."""
        while not self.worker.poll(0.05):
            if should_stop():
                return None
        try:
            chunk = self.worker.receive()
        except RuntimeError:
            if should_stop():  # a signal to the whole group ended the worker first
                return None
            raise
        self.pending = False
        return chunk

    def close(self) -> None:
        """Stop the worker; a chunk still being collected is dropped (it was never counted)."""
        self.worker.close(grace_s=0.0 if self.pending else 2.0)
