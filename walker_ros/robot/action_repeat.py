"""Action repeat: a policy that decides every k-th 50 Hz step and holds its command between.
No ROS. Training steps `ActionRepeat(env, k)` (one transition per decision, the k rewards
summed); deployment wraps the act in `RepeatAct`, which answers every observation, so the same
model file runs in a policy node at the sim's rate with no parameter of its own.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

from walker_ros.robot.command_history import HistoryAct
from walker_ros.robot.walker_env import FALL_REWARD


class ActionRepeat(gym.Wrapper):
    """Each step applies the action for `repeat` env steps (fewer where the episode ends)
    and returns the last observation and the summed reward. The info says how the episode
    ended (`outcome`: a summed reward no longer reads as a fall) and `env_steps`."""

    def __init__(self, env: gym.Env, repeat: int):
        if repeat < 1:
            raise ValueError(f"action_repeat must be at least 1, got {repeat}")
        super().__init__(env)
        self.action_repeat = repeat

    def step(self, action):
        total, steps, done = 0.0, 0, False
        while steps < self.action_repeat and not done:
            obs, reward, terminated, truncated, info = self.env.step(action)
            total, steps = total + float(reward), steps + 1
            done = terminated or truncated
        info = dict(info, env_steps=steps)
        if done and not info.get("outcome"):
            fell = terminated and reward == FALL_REWARD
            info["outcome"] = "fell" if fell else "finished" if terminated else "time_limit"
        return obs, total, terminated, truncated, info


def repeat_of(env: gym.Env) -> int:
    """The action repeat of an env (1 where no ActionRepeat wraps it)."""
    try:
        return env.get_wrapper_attr("action_repeat")
    except AttributeError:
        return 1


class RepeatAct:
    """`act(obs)` that asks `act` at the first observation of an episode and then at the
    observation nearest `repeat` physics steps after its last decision, and sends the command
    it holds in between. It counts one physics step per observation unless `at(step)` tells
    it the step of the next one (a lockstep sim at control_period p answers every p-th step):
    at any control rate the model then decides about as often as it was trained, and never
    holds a command longer than the rate makes it. `reset()` (a policy node calls it at each
    episode's first observation) starts again and resets `act` where it has a reset of its own."""

    def __init__(self, act: Callable[[np.ndarray], np.ndarray], repeat: int):
        self.act, self.repeat = act, repeat
        self.now = 0  # the physics step of the next observation (only differences count)
        self.decided_at: int | None = None
        self.called_at: int | None = None
        self.held = np.zeros(0, dtype=np.float32)

    def reset(self) -> None:
        self.decided_at = self.called_at = None
        if hasattr(self.act, "reset"):
            self.act.reset()

    def at(self, step: int) -> None:
        """The next observation is of physics step `step`."""
        self.now = step

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        if self.due():
            self.held, self.decided_at = self.act(obs), self.now
        self.called_at, self.now = self.now, self.now + 1
        return self.held

    def due(self) -> bool:
        """Due when this observation is at least as near `repeat` steps after the last
        decision as the next one (as far on as this one is from the one before) will be, and
        when the clock went back (a restarted sim)."""
        if self.decided_at is None or self.called_at is None:
            return True
        elapsed, spacing = self.now - self.decided_at, self.now - self.called_at
        return elapsed < 0 or 2 * elapsed >= 2 * self.repeat - spacing


def decides_every(act: Callable[[np.ndarray], np.ndarray], every: int):
    """A deployed act deciding every `every`-th step instead of as its file says."""
    inner = act.act if isinstance(act, RepeatAct) else act
    return RepeatAct(inner, every) if every > 1 else inner


def deployed_act(actor: Callable[[np.ndarray], np.ndarray], history: int, repeat: int):
    """An actor as it runs on the robot: fed its last `history` commands (HistoryAct) and
    deciding every `repeat`-th step (RepeatAct), as it was trained."""
    act = HistoryAct(actor, history) if history else actor
    return RepeatAct(act, repeat) if repeat > 1 else act
