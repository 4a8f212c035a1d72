"""The networks of TD3 with memory (LSTM-TD3, Meng et al. 2021): an LSTM reads the last steps'
(observation, command) pairs, and its last output joins the current observation in the MLP.

The window comes with the observation (walker_ros.robot.memory), so the replay buffer, the
update and the checkpoints are TD3's own (`TD3Config.memory`). The LSTM's state is recomputed
over the window at every step rather than carried: what the deployed act remembers is what
training saw, step for step, as in LSTM-TD3 and the MLP-window hardcore walkers.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from walker_ros.deployment.numpy_policies import observation_dim


class LSTM(nn.Module):
    """One LSTM layer over a whole window, its last output: the input projection of every
    step in one product, then the steps unrolled (few and small: torch.compile fuses them,
    which nn.LSTM's backward does not allow). torch's gate order and initialisation."""

    def __init__(self, inputs: int, units: int):
        super().__init__()
        self.input = nn.Linear(inputs, 4 * units)
        self.hidden = nn.Linear(units, 4 * units, bias=False)
        bound = units**-0.5
        for weight in self.parameters():
            nn.init.uniform_(weight, -bound, bound)

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        """[batch, steps, inputs] -> the last hidden state, [batch, units]."""
        gates = self.input(window)
        h = c = torch.zeros(len(window), self.hidden.in_features, device=window.device)
        for t in range(window.shape[1]):
            i, f, g, o = (gates[:, t] + self.hidden(h)).chunk(4, dim=1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
            h = torch.sigmoid(o) * torch.tanh(c)
        return h


class MemoryNet(nn.Module):
    """The LSTM over the window, then an MLP of [observation, memory, extra inputs]."""

    def __init__(self, input_dim, act_dim, extra, out, hidden, memory, units, layer_norm):
        super().__init__()
        self.memory, self.layer_norm = memory, layer_norm
        self.obs_dim = observation_dim(input_dim, memory, act_dim)
        self.lstm = LSTM(self.obs_dim + act_dim, units)
        self.fc1 = nn.Linear(self.obs_dim + units + extra, hidden[0])
        self.fc2 = nn.Linear(hidden[0], hidden[1])
        self.out = nn.Linear(hidden[1], out)

    def forward(self, x: torch.Tensor, *extra: torch.Tensor) -> torch.Tensor:
        obs, window = x[:, : self.obs_dim], x[:, self.obs_dim :]
        memory = self.lstm(window.reshape(len(x), self.memory, -1))
        h = torch.cat([obs, memory, *extra], dim=1)
        h = self._activation(self.fc1(h))
        h = self._activation(self.fc2(h))
        return self.out(h.float())

    def _activation(self, h: torch.Tensor) -> torch.Tensor:
        if self.layer_norm:
            h = F.layer_norm(h, h.shape[-1:])
        return F.relu(h)


class MemoryActor(nn.Module):
    """Deterministic policy with memory: observation and window -> action in [-1, 1]."""

    def __init__(self, input_dim: int, act_dim: int, hidden, memory: int, units: int):
        super().__init__()
        self.net = MemoryNet(input_dim, act_dim, 0, act_dim, hidden, memory, units, False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(x))


class MemoryTwinCritic(nn.Module):
    """Q1 and Q2 with memory, each with an LSTM of its own (TwinCritic's interface)."""

    def __init__(self, input_dim, act_dim, hidden, memory, units, layer_norm=False):
        super().__init__()
        args = (input_dim, act_dim, act_dim, 1, hidden, memory, units, layer_norm)
        self.first, self.second = MemoryNet(*args), MemoryNet(*args)

    def forward(self, x: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Both critics' Q values, [2, batch, 1]."""
        return torch.stack([self.first(x, act), self.second(x, act)])

    def q1(self, x: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.first(x, act)
