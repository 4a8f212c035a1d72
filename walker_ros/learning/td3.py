"""TD3 (Fujimoto, van Hoof and Meger, 2018), read top to bottom as the paper's Algorithm 1.

Networks, replay buffer, the update and save/load live here; the loop that feeds it experience
is `walker_ros.learning.training`. Plain torch and numpy, no ROS.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from walker_ros.errors import ModelError


@dataclass
class TD3Config:
    """TD3 settings; defaults are the RL Zoo's tuned values for BipedalWalker-v3."""

    gamma: float = 0.98
    """Discount factor."""
    tau: float = 0.005
    """Polyak factor for the target networks."""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor."""
    critic_lr: float = 1e-3
    """Adam learning rate of the twin critics."""
    batch_size: int = 256
    """Transitions per gradient step."""
    buffer_size: int = 200_000
    """Replay buffer capacity (oldest transitions are overwritten)."""
    learning_starts: int = 10_000
    """No updates (and uniform-random actions) for this many first steps."""
    exploration_noise: float = 0.1
    """Std of the Gaussian noise added to the actor's action while collecting."""
    policy_noise: float = 0.2
    """Std of the target policy smoothing noise."""
    noise_clip: float = 0.5
    """Clip of the target policy smoothing noise."""
    policy_delay: int = 2
    """Actor and target networks update once per this many critic updates."""
    hidden: tuple[int, int] = (400, 300)
    """Hidden layer widths of actor and critics."""
    bf16: bool = False
    """Run hidden layers under bfloat16 autocast (output layers stay fp32)."""
    critic_warmup: int = 0
    """Updates in which only the critics (and their targets) learn: an actor a run starts
    from (`TD3.start_from`) waits for critics that know it."""
    anchor: float = 0.0
    """With an actor from `TD3.start_from`: the actor loss adds anchor x mean |Q| x the mean
    squared distance of its actions from the starting actor's (TD3+BC's term, alpha = 1 /
    anchor, with the starting actor in place of a dataset's actions): it improves near where
    it began. 0: plain TD3."""


class Actor(nn.Module):
    """Deterministic policy: observation -> action in [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, int]):
        super().__init__()
        self.fc1 = nn.Linear(obs_dim, hidden[0])
        self.fc2 = nn.Linear(hidden[0], hidden[1])
        self.out = nn.Linear(hidden[1], act_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = F.relu(self.fc2(F.relu(self.fc1(obs))))
        return torch.tanh(self.out(h.float()))


class NumpyActor:
    """The actor's forward pass in numpy for one observation at a time (deployment): torch's
    per-call overhead makes it several times slower at batch size 1."""

    def __init__(self, actor: Actor):
        self.layers = [
            (layer.weight.detach().numpy().T.copy(), layer.bias.detach().numpy().copy())
            for layer in (actor.fc1, actor.fc2, actor.out)
        ]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        (w1, b1), (w2, b2), (w3, b3) = self.layers
        h = np.maximum(np.asarray(obs, dtype=np.float32) @ w1 + b1, 0.0)
        h = np.maximum(h @ w2 + b2, 0.0)
        return np.tanh(h @ w3 + b3)


class Critic(nn.Module):
    """Q(s, a): one of the twin critics."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, int]):
        super().__init__()
        self.fc1 = nn.Linear(obs_dim + act_dim, hidden[0])
        self.fc2 = nn.Linear(hidden[0], hidden[1])
        self.out = nn.Linear(hidden[1], 1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        h = F.relu(self.fc2(F.relu(self.fc1(torch.cat([obs, act], dim=1)))))
        with torch.autocast("cpu", enabled=False):
            return self.out(h.float())


class ReplayBuffer:
    """Fixed-size ring buffer of transitions, stored as float32 tensors."""

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, generator: torch.Generator):
        self.capacity = capacity
        self.generator = generator
        self.obs = torch.zeros(capacity, obs_dim)
        self.actions = torch.zeros(capacity, act_dim)
        self.rewards = torch.zeros(capacity, 1)
        self.next_obs = torch.zeros(capacity, obs_dim)
        self.terminated = torch.zeros(capacity, 1)
        self.size = 0
        self.pos = 0

    def add(self, obs, action, reward: float, next_obs, terminated: bool) -> None:
        i = self.pos
        self.obs[i] = torch.as_tensor(obs)
        self.actions[i] = torch.as_tensor(action)
        self.rewards[i, 0] = float(reward)
        self.next_obs[i] = torch.as_tensor(next_obs)
        self.terminated[i, 0] = float(terminated)
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int) -> tuple[torch.Tensor, ...]:
        idx = torch.randint(0, self.size, (batch_size,), generator=self.generator)
        return (
            self.obs[idx],
            self.actions[idx],
            self.rewards[idx],
            self.next_obs[idx],
            self.terminated[idx],
        )

    def state_dict(self) -> dict:
        n = self.size  # clone: torch.save of a slice writes the whole preallocated storage
        return {
            "obs": self.obs[:n].clone(),
            "actions": self.actions[:n].clone(),
            "rewards": self.rewards[:n].clone(),
            "next_obs": self.next_obs[:n].clone(),
            "terminated": self.terminated[:n].clone(),
            "pos": torch.tensor(self.pos),
        }

    def load_state_dict(self, state: dict) -> None:
        n = len(state["obs"])
        for name in ("obs", "actions", "rewards", "next_obs", "terminated"):
            getattr(self, name)[:n] = state[name]
        self.size = n
        self.pos = int(state["pos"])


class TD3:
    """The learner: acts with exploration noise and updates from its replay buffer."""

    def __init__(self, obs_dim: int, act_dim: int, config: TD3Config | None = None, seed: int = 0):
        self.config = config or TD3Config()
        cfg = self.config
        self.obs_dim, self.act_dim = obs_dim, act_dim
        torch.manual_seed(seed)
        self.generator = torch.Generator().manual_seed(seed)
        self.actor = Actor(obs_dim, act_dim, cfg.hidden)
        self.critic1 = Critic(obs_dim, act_dim, cfg.hidden)
        self.critic2 = Critic(obs_dim, act_dim, cfg.hidden)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic1_target = copy.deepcopy(self.critic1)
        self.critic2_target = copy.deepcopy(self.critic2)
        for net in (self.actor_target, self.critic1_target, self.critic2_target):
            net.requires_grad_(False)
        self.critic_params = [*self.critic1.parameters(), *self.critic2.parameters()]
        self.actor_optimizer = torch.optim.Adam(
            self.actor.parameters(), lr=cfg.actor_lr, fused=True
        )
        self.critic_optimizer = torch.optim.Adam(self.critic_params, lr=cfg.critic_lr, fused=True)
        self.buffer = ReplayBuffer(obs_dim, act_dim, cfg.buffer_size, self.generator)
        self.updates = 0
        self.start_actor: Actor | None = None  # what `anchor` keeps the actor near

    @torch.no_grad()
    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one observation (evaluation and deployment)."""
        return self.actor(torch.as_tensor(obs, dtype=torch.float32)[None])[0].numpy()

    def update(self) -> dict[str, float]:
        """One critic step, and every `policy_delay` steps an actor and target step."""
        cfg = self.config
        obs, actions, rewards, next_obs, terminated = self.buffer.sample(cfg.batch_size)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
            with torch.no_grad():
                noise = torch.randn(actions.shape, generator=self.generator) * cfg.policy_noise
                noise = noise.clamp(-cfg.noise_clip, cfg.noise_clip)
                next_actions = (self.actor_target(next_obs) + noise).clamp(-1.0, 1.0)
                target_q = torch.min(
                    self.critic1_target(next_obs, next_actions),
                    self.critic2_target(next_obs, next_actions),
                )
                y = rewards + cfg.gamma * (1.0 - terminated) * target_q
            critic_loss = F.mse_loss(self.critic1(obs, actions), y) + F.mse_loss(
                self.critic2(obs, actions), y
            )
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        self.updates += 1
        losses = {"critic_loss": critic_loss.item()}

        if self.updates % cfg.policy_delay == 0:
            pairs = [(self.critic1, self.critic1_target), (self.critic2, self.critic2_target)]
            if self.updates > cfg.critic_warmup:
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=cfg.bf16):
                    action = self.actor(obs)
                    q = self.critic1(obs, action)
                    actor_loss = -q.mean()
                    if self.start_actor is not None:
                        with torch.no_grad():
                            start = self.start_actor(obs)
                        distance = F.mse_loss(action, start)
                        actor_loss = actor_loss + cfg.anchor * q.abs().mean().detach() * distance
                self.actor_optimizer.zero_grad(set_to_none=True)
                actor_loss.backward(inputs=list(self.actor.parameters()))
                self.actor_optimizer.step()
                pairs.insert(0, (self.actor, self.actor_target))
                losses["actor_loss"] = actor_loss.item()
            with torch.no_grad():
                for net, target in pairs:
                    for p, p_target in zip(net.parameters(), target.parameters()):
                        p_target.lerp_(p, cfg.tau)
        return losses

    def start_from(self, policy: TD3, source: str | Path) -> None:
        """Begin from `policy`'s actor (loaded from `source`), as the actor and its target;
        the critics stay untrained. ModelError when its shape differs from this learner's."""
        theirs = (policy.obs_dim, policy.act_dim, tuple(policy.config.hidden))
        mine = (self.obs_dim, self.act_dim, tuple(self.config.hidden))
        if theirs != mine:
            raise ModelError(
                f"{source}: actor of (inputs, outputs, hidden) {theirs}, this run needs {mine}"
            )
        self.actor.load_state_dict(policy.actor.state_dict())
        self.actor_target.load_state_dict(policy.actor.state_dict())
        if self.config.anchor > 0:
            self.start_actor = copy.deepcopy(self.actor).requires_grad_(False)

    # Persistence: tensors only, loaded with weights_only=True (nothing is unpickled).

    def policy_state(self, target: bool = False) -> dict:
        """What deployment needs: the actor (or with `target` its Polyak average) as it is
        now, a copy that later updates leave alone, and the settings that shape it."""
        actor = self.actor_target if target else self.actor
        return {
            "format": "walker_ros.td3/1",
            "config": json.dumps(dataclasses.asdict(self.config)),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "actor": {name: t.clone() for name, t in actor.state_dict().items()},
        }

    def training_state(self) -> dict:
        """Everything needed to resume training exactly where it stopped."""
        state = self.policy_state()
        nets = ("critic1", "critic2", "actor_target", "critic1_target", "critic2_target")
        state.update({name: getattr(self, name).state_dict() for name in nets})
        state["actor_optimizer"] = self.actor_optimizer.state_dict()
        state["critic_optimizer"] = self.critic_optimizer.state_dict()
        state["buffer"] = self.buffer.state_dict()
        state["updates"] = self.updates
        state["torch_rng"] = self.generator.get_state()
        if self.start_actor is not None:
            state["start_actor"] = self.start_actor.state_dict()
        return state

    def load_training_state(self, state: dict) -> None:
        nets = ("actor", "critic1", "critic2", "actor_target", "critic1_target", "critic2_target")
        for name in nets:
            getattr(self, name).load_state_dict(state[name])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.updates = int(state["updates"])
        self.generator.set_state(state["torch_rng"])
        if "start_actor" in state:
            self.start_actor = copy.deepcopy(self.actor).requires_grad_(False)
            self.start_actor.load_state_dict(state["start_actor"])

    @classmethod
    def load_policy(cls, path: str | Path) -> TD3:
        """A TD3 whose actor comes from a model file; raises ModelError on any bad file."""
        state = load_tensors(path)
        if state.get("format") != "walker_ros.td3/1":
            raise ModelError(f"{path}: not a walker_ros TD3 model")
        try:
            known = {f.name for f in dataclasses.fields(TD3Config)}  # older files: more fields
            fields = {k: v for k, v in json.loads(state["config"]).items() if k in known}
            fields["hidden"] = tuple(fields["hidden"])
            agent = cls(int(state["obs_dim"]), int(state["act_dim"]), TD3Config(**fields))
            agent.actor.load_state_dict(state["actor"])
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise ModelError(f"{path}: TD3 model does not match: {err}") from None
        return agent


def save_tensors(state: dict, path: str | Path) -> None:
    """Write atomically: a crash leaves the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def load_tensors(path: str | Path) -> dict:
    """Load a torch file without unpickling code; ModelError when missing or corrupt."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:  # torch raises many types for a corrupt file
        raise ModelError(f"{path}: cannot read model file ({type(err).__name__})") from None
    if not isinstance(state, dict):
        raise ModelError(f"{path}: not a walker_ros model file")
    return state
