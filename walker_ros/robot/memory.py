"""What a policy with memory reads: its observation and the last `length` steps before it,
each an (observation, command) pair. No ROS.

The window starts empty (zeros) at every episode, and an LSTM reads it anew at every step
(walker_ros.learning.td3.lstm): training (`MemoryObservation`) and deployment (`MemoryAct`) see
the very same input, so a model acts in a policy node exactly as it learned. The input is the
observation followed by the window, oldest pair first.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np

from walker_ros.contract import ACT_DIM


class Memory:
    """The last `length` (observation, command) pairs, oldest first."""

    def __init__(self, length: int, obs_dim: int):
        self.pair = obs_dim + ACT_DIM
        self.window = np.zeros(length * self.pair, dtype=np.float32)

    @staticmethod
    def input_dim(length: int, obs_dim: int) -> int:
        return obs_dim + length * (obs_dim + ACT_DIM)

    def input(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([obs, self.window]).astype(np.float32, copy=False)

    def record(self, obs: np.ndarray, action: np.ndarray) -> None:
        if len(self.window):
            self.window[: -self.pair] = self.window[self.pair :]
            self.window[-self.pair :] = np.concatenate([obs, np.clip(action, -1.0, 1.0)])

    def clear(self) -> None:
        self.window[:] = 0.0


class MemoryObservation(gym.Wrapper):
    """An env whose observation is `Memory.input(obs)` (for training)."""

    def __init__(self, env: gym.Env, length: int):
        super().__init__(env)
        obs_dim = env.observation_space.shape[0]
        self.memory, self.memory_length = Memory(length, obs_dim), length
        size = Memory.input_dim(length, obs_dim) - obs_dim
        low = np.concatenate([env.observation_space.low, np.full(size, -np.inf)])
        high = np.concatenate([env.observation_space.high, np.full(size, np.inf)])
        self.observation_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32))
        self.obs = np.zeros(obs_dim, dtype=np.float32)

    def reset(self, **kwargs):
        self.obs, info = self.env.reset(**kwargs)
        self.memory.clear()
        return self.memory.input(self.obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.memory.record(self.obs, action)
        self.obs = obs
        return self.memory.input(obs), reward, terminated, truncated, info


def memory_of(env: gym.Env) -> int:
    """The window length of an env's observation (0 where no MemoryObservation wraps it)."""
    try:
        return env.get_wrapper_attr("memory_length")
    except AttributeError:
        return 0


class MemoryAct:
    """`act(obs)` for an actor that reads the window too; `reset()` (a policy node calls it
    at each episode's first observation) empties the window, as the training env's reset."""

    def __init__(self, actor: Callable[[np.ndarray], np.ndarray], length: int, obs_dim: int):
        self.actor = actor
        self.memory = Memory(length, obs_dim)

    def reset(self) -> None:
        self.memory.clear()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action = self.actor(self.memory.input(obs))
        self.memory.record(obs, action)
        return action
