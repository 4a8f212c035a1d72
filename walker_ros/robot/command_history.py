"""What a policy may know besides the observation: the commands it sent last. No ROS.

A robot's controller always knows what it commanded; with command latency that is the part of
the state the sensors cannot show yet. An actor trained on `input(obs)` sees the observation
followed by its last `length` commands (actions in [-1, 1]), newest first. The history runs
on across episodes (zeros only at the very start), because a policy node cannot tell where
one episode ends; training does the same. Training (`HistoryObservation`) and deployment
(`HistoryAct`) share this class.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

from walker_ros.contract import ACT_DIM, OBS_DIM


class CommandHistory:
    """The last `length` commands, newest first."""

    def __init__(self, length: int):
        self.length = length
        self.commands = np.zeros(length * ACT_DIM, dtype=np.float32)

    @staticmethod
    def length_for(input_dim: int) -> int:
        """How many commands an actor with `input_dim` inputs expects."""
        extra = input_dim - OBS_DIM
        if extra < 0 or extra % ACT_DIM:
            raise ValueError(f"an input of {input_dim} values is not {OBS_DIM} + k * {ACT_DIM}")
        return extra // ACT_DIM

    def input(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self.commands]).astype(np.float32, copy=False)

    def record(self, action: np.ndarray) -> None:
        if self.length:
            self.commands[ACT_DIM:] = self.commands[:-ACT_DIM]
            self.commands[:ACT_DIM] = np.clip(action, -1.0, 1.0)


class HistoryAct:
    """`act(obs)` for an actor that also reads its own last commands."""

    def __init__(self, actor: Callable[[np.ndarray], np.ndarray], length: int):
        self.actor = actor
        self.history = CommandHistory(length)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self.actor(self.history.input(obs))
        self.history.record(action)
        return action


class HistoryObservation(gym.Wrapper):
    """An env whose observation is `CommandHistory.input(obs)` (for training)."""

    def __init__(self, env: gym.Env, length: int):
        super().__init__(env)
        self.history = CommandHistory(length)
        low = np.concatenate([env.observation_space.low, -np.ones(length * ACT_DIM)])
        high = np.concatenate([env.observation_space.high, np.ones(length * ACT_DIM)])
        self.observation_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32))

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self.history.input(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.history.record(action)
        return self.history.input(obs), reward, terminated, truncated, info
