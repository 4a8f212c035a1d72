"""A branching DQN over discretised torques: one Q head per joint (Tavakoli et al., "Action
Branching Architectures for Deep Reinforcement Learning", 2018), so 4 joints x `bins` outputs
stand for bins^4 joint actions. A shared trunk, a dueling head per branch (a state value plus
each bin's advantage), double-Q targets averaged over the branches, epsilon-greedy per joint.

Its loop is training.py beside it (train_dqn). No ROS.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from walker_ros.deployment.numpy_policies import TORCH_FORMATS
from walker_ros.errors import ModelError

FORMAT = TORCH_FORMATS["dqn"]  # the policy file's kind, checked on load


@dataclass
class DQNConfig:
    bins: int = 25
    """Torque levels per joint, evenly from -1 to 1 (Tianshou's branching DQN: 25)."""
    hidden: tuple[int, int] = (256, 256)
    dueling: bool = True
    """Each branch is a state value plus advantages (else plain Q outputs)."""
    double: bool = True
    """Targets evaluate the online net's greedy bins with the target net (double Q)."""
    gamma: float = 0.99
    learning_rate: float = 3e-4
    batch_size: int = 128
    buffer_size: int = 200_000
    learning_starts: int = 10_000
    update_every: int = 8
    """Env steps per gradient step (Tianshou's branching DQN on BipedalWalker: 16)."""
    tau: float = 0.005
    """Polyak step of the target net after each update."""
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    epsilon_steps: int = 200_000
    """Env steps over which epsilon falls linearly from start to end."""
    fall_reward: float | None = -10.0
    """Training-only reward for a fall instead of the env's -100 (None keeps -100)."""


class BranchingQ(nn.Module):
    """obs -> trunk -> one head per joint: Q of every bin, shape (batch, joints, bins)."""

    def __init__(self, obs_dim: int, joints: int, config: DQNConfig):
        super().__init__()
        width = config.hidden
        self.trunk = nn.Sequential(
            nn.Linear(obs_dim, width[0]), nn.ReLU(), nn.Linear(width[0], width[1]), nn.ReLU()
        )
        self.joints, self.bins, self.dueling = joints, config.bins, config.dueling
        self.advantage = nn.Linear(width[1], joints * config.bins)
        self.value = nn.Linear(width[1], joints) if config.dueling else None

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = self.trunk(obs)
        a = self.advantage(h).view(-1, self.joints, self.bins)
        if self.value is None:
            return a
        return self.value(h).unsqueeze(-1) + a - a.mean(dim=-1, keepdim=True)


class DQN:
    """The learner: online and target nets, Adam, a replay buffer of bin indices."""

    def __init__(self, obs_dim: int, joints: int, config: DQNConfig, seed: int = 0):
        torch.manual_seed(seed)
        self.config, self.obs_dim, self.joints = config, obs_dim, joints
        self.net = BranchingQ(obs_dim, joints, config)
        self.target = BranchingQ(obs_dim, joints, config)
        self.target.load_state_dict(self.net.state_dict())
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.learning_rate)
        n = config.buffer_size
        self.buffer = {
            "obs": np.zeros((n, obs_dim), np.float32),
            "bins": np.zeros((n, joints), np.int64),
            "reward": np.zeros(n, np.float32),
            "next_obs": np.zeros((n, obs_dim), np.float32),
            "terminated": np.zeros(n, np.float32),
        }
        self.size = self.cursor = 0
        self.rng = np.random.default_rng(seed)
        self.levels = np.linspace(-1.0, 1.0, config.bins, dtype=np.float32)

    def act(self, obs: np.ndarray, epsilon: float) -> np.ndarray:
        """Bin indices: each joint's greedy bin, or with probability epsilon a random one."""
        with torch.no_grad():
            greedy = self.net(torch.as_tensor(obs[None])).argmax(dim=-1)[0].numpy()
        explore = self.rng.random(self.joints) < epsilon
        return np.where(explore, self.rng.integers(0, self.config.bins, self.joints), greedy)

    def add(self, obs, bins, reward: float, next_obs, terminated: bool) -> None:
        i = self.cursor
        for key, value in zip(self.buffer, (obs, bins, reward, next_obs, terminated)):
            self.buffer[key][i] = value
        self.cursor = (i + 1) % self.config.buffer_size
        self.size = min(self.size + 1, self.config.buffer_size)

    def update(self) -> float:
        """One gradient step on a sampled batch; returns the loss."""
        cfg = self.config
        idx = self.rng.integers(0, self.size, cfg.batch_size)
        obs, bins, reward, next_obs, terminated = (
            torch.as_tensor(self.buffer[k][idx]) for k in self.buffer
        )
        with torch.no_grad():
            next_q = self.target(next_obs)
            chooser = self.net(next_obs) if cfg.double else next_q
            best = next_q.gather(-1, chooser.argmax(dim=-1, keepdim=True)).squeeze(-1)
            target = reward + cfg.gamma * (1.0 - terminated) * best.mean(dim=1)
        q = self.net(obs).gather(-1, bins.unsqueeze(-1)).squeeze(-1)
        loss = F.smooth_l1_loss(q, target.unsqueeze(1).expand_as(q))
        self.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), 10.0)
        self.optimizer.step()
        with torch.no_grad():
            for p, tp in zip(self.net.parameters(), self.target.parameters()):
                tp.lerp_(p, cfg.tau)
        return loss.item()

    def policy_state(self) -> dict:
        """What the deployed act loads (numpy_policies.GreedyPolicy): the net and the layout."""
        net = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
        return {"format": FORMAT, "bins": self.config.bins, "joints": self.joints, "net": net}

    def training_state(self) -> dict:
        n = self.size
        return {
            "config": json.dumps(dataclasses.asdict(self.config)),
            "net": self.net.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": {k: torch.from_numpy(v[:n].copy()) for k, v in self.buffer.items()},
            "cursor": self.cursor,
            "rng": json.dumps(self.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
        }

    def load_training_state(self, state: dict) -> None:
        theirs = json.loads(state["config"])
        for key in ("bins", "hidden", "dueling"):
            if list(np.atleast_1d(theirs[key])) != list(np.atleast_1d(getattr(self.config, key))):
                raise ModelError(f"the checkpoint's {key} is {theirs[key]}")
        self.net.load_state_dict(state["net"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        n = len(state["buffer"]["reward"])
        for key, value in state["buffer"].items():
            self.buffer[key][:n] = value.numpy()
        self.size, self.cursor = n, int(state["cursor"])
        self.rng.bit_generator.state = json.loads(state["rng"])
        torch.set_rng_state(state["torch_rng"])
