"""TD3 (Fujimoto, van Hoof and Meger, 2018), read top to bottom as the paper's Algorithm 1.

Networks, replay buffer, the update and save/load live here; the loop that feeds it experience
is training.py beside it. Plain torch and numpy, no ROS.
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
from torch.func import functional_call, grad_and_value
from torch.nn import functional as F
from torch.optim.adam import adam

from walker_ros.deployment.numpy_policies import (
    TORCH_FORMATS,
    DeployedPolicy,
    NumpyActor,
    NumpyMemoryActor,
    as_arrays,
)
from walker_ros.errors import ModelError
from walker_ros.learning.common.checkpoints import load_tensors
from walker_ros.learning.td3.lstm import MemoryActor, MemoryTwinCritic

TD3_FORMAT, LSTM_FORMAT = TORCH_FORMATS["td3"], TORCH_FORMATS["lstm"]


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
    layer_norm: bool = False
    """Normalise each critic hidden layer over its units (a layer norm without learned scale
    or shift) before its ReLU: fewer steps to solved here (docs/models.md, the fast recipe)."""
    n_step: int = 1
    """Rewards summed into each critic target: the target of step t bootstraps from the
    state n steps later, or fewer where the episode ends or the buffer's next row is not the
    same stream's next step (ReplayBuffer.n_step_batch)."""
    memory: int = 0
    """Past steps (observation and command) an LSTM reads before the MLP (LSTM-TD3,
    walker_ros.learning.td3.lstm; the env's MemoryObservation appends them); 0: plain TD3."""
    lstm_units: int = 64
    """With memory: the LSTM's width."""
    action_repeat: int = 1
    """50 Hz steps each decision holds its command for (the training env's ActionRepeat,
    recorded so the deployed act decides as often: RepeatAct)."""
    decide_every: int = 0
    """50 Hz steps between the deployed act's decisions; 0: action_repeat's. Training never
    reads it: it is set in a file after training (tools/decide_every.py) where selection
    episodes found the model walks better deciding more often than it learned to."""

    @property
    def deployed_repeat(self) -> int:
        """How often the deployed act decides (RepeatAct): decide_every, else action_repeat."""
        return self.decide_every or self.action_repeat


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


def numpy_actor(actor: nn.Module) -> NumpyActor | NumpyMemoryActor:
    """The actor's numpy form for one input at a time (walker_ros.deployment.numpy_policies):
    NumpyActor, or with memory NumpyMemoryActor; picklable (a worker process collects with
    it)."""
    weights = as_arrays(actor.state_dict())
    if isinstance(actor, MemoryActor):
        net = {name.removeprefix("net."): t for name, t in weights.items()}
        return NumpyMemoryActor(net, actor.net.obs_dim, actor.net.memory)
    return NumpyActor(weights)


def deployed(agent: TD3):
    """The agent's actor as it runs on the robot (DeployedPolicy.act): the very act a policy
    node runs from the `.npz` written beside its `.pt`. ModelError when its input fits
    neither a command history nor a window."""
    return DeployedPolicy.from_state(agent.policy_state()).act()


class Critic(nn.Module):
    """Q(s, a): one of the twin critics, as the checkpoint files store each."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, int]):
        super().__init__()
        self.fc1 = nn.Linear(obs_dim + act_dim, hidden[0])
        self.fc2 = nn.Linear(hidden[0], hidden[1])
        self.out = nn.Linear(hidden[1], 1)


class TwinCritic(nn.Module):
    """The twin critics Q1 and Q2 as one module: each layer holds both critics' weights
    stacked ([2, out, in]), so one batched matmul (baddbmm) runs a layer of both. Eager torch
    on a CPU spends much of a small update on per-op overhead; this halves the critic ops.
    Parameters in Critic's order (fc1 weight, fc1 bias, ..., out bias), each a stack of two;
    `layer_norm` adds none (TD3Config.layer_norm)."""

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: tuple[int, int], layer_norm: bool = False
    ):
        super().__init__()
        self.layer_norm = layer_norm
        pair = [Critic(obs_dim, act_dim, hidden) for _ in range(2)]  # nn.Linear's own init
        self.load_pair_state(*(critic.state_dict() for critic in pair))

    def load_pair_state(self, first: dict, second: dict) -> None:
        """Take two separate critics' state dicts (the checkpoint layout)."""
        for key in first:
            stacked = torch.stack([first[key], second[key]]).detach()
            name = key.replace(".", "_")
            if hasattr(self, name):
                with torch.no_grad():
                    getattr(self, name).copy_(stacked)
            else:
                self.register_parameter(name, nn.Parameter(stacked.clone()))

    def pair_state(self) -> tuple[dict, dict]:
        """Each critic's state dict as a separate Critic's (the checkpoint layout)."""
        named = [(key.replace("_", "."), t.detach().cpu()) for key, t in self.state_dict().items()]
        return tuple({key: t[i].clone() for key, t in named} for i in range(2))

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Both critics' Q values, [2, batch, 1]."""
        x = torch.cat([obs, act], dim=1).expand(2, -1, -1)
        h = self._activation(torch.baddbmm(self.fc1_bias[:, None], x, self.fc1_weight.mT))
        h = self._activation(torch.baddbmm(self.fc2_bias[:, None], h, self.fc2_weight.mT))
        with torch.autocast(x.device.type, enabled=False):
            return torch.baddbmm(self.out_bias[:, None], h.float(), self.out_weight.mT)

    def q1(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """Q1 alone (the actor's loss), [batch, 1]."""
        x = torch.cat([obs, act], dim=1)
        h = self._activation(F.linear(x, self.fc1_weight[0], self.fc1_bias[0]))
        h = self._activation(F.linear(h, self.fc2_weight[0], self.fc2_bias[0]))
        with torch.autocast(x.device.type, enabled=False):
            return F.linear(h.float(), self.out_weight[0], self.out_bias[0])

    def _activation(self, h: torch.Tensor) -> torch.Tensor:
        if self.layer_norm:
            h = F.layer_norm(h, h.shape[-1:])
        return F.relu(h)


class ReplayBuffer:
    """Fixed-size ring buffer of transitions: one float32 table whose columns (obs, actions,
    rewards, next_obs, terminated) are views, so a sample is one gather."""

    COLUMNS = ("obs", "actions", "rewards", "next_obs", "terminated")

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        capacity: int,
        generator: torch.Generator,
        device: torch.device | str = "cpu",
    ):
        self.capacity = capacity
        self.generator = generator  # on the CPU: the same draws on every device
        self.widths = (obs_dim, act_dim, 1, obs_dim, 1)
        self.table = torch.zeros(capacity, sum(self.widths), device=device)
        for name, column in zip(self.COLUMNS, self.table.split(self.widths, dim=1)):
            setattr(self, name, column)
        self.size = 0
        self.pos = 0

    def add(self, obs, action, reward: float, next_obs, terminated: bool) -> None:
        self.add_many(
            np.asarray(obs)[None],
            np.asarray(action)[None],
            [reward],
            np.asarray(next_obs)[None],
            [terminated],
        )

    def add_many(self, obs, actions, rewards, next_obs, terminated) -> None:
        """Transitions in order, as rows (arrays of n rows, or sequences of n values)."""
        columns = [obs, actions, rewards, next_obs, terminated]
        if len(rewards) == 0:
            return
        rows = np.concatenate(
            [np.asarray(c, dtype=np.float32).reshape(len(c), -1) for c in columns], axis=1
        )
        rows = torch.from_numpy(rows).to(self.table.device)
        start = 0
        while start < len(rows):  # in pieces where the ring wraps
            n = min(len(rows) - start, self.capacity - self.pos)
            self.table[self.pos : self.pos + n] = rows[start : start + n]
            start += n
            self.pos = (self.pos + n) % self.capacity
            self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int) -> tuple[torch.Tensor, ...]:
        idx = torch.randint(0, self.size, (batch_size,), generator=self.generator)
        return self.table[idx.to(self.table.device)].split(self.widths, dim=1)

    def sample_n_step(self, batch_size: int, n: int, gamma: float) -> tuple[torch.Tensor, ...]:
        idx = torch.randint(0, self.size, (batch_size,), generator=self.generator)
        return self.n_step_batch(idx.to(self.table.device), n, gamma)

    def n_step_batch(self, idx: torch.Tensor, n: int, gamma: float) -> tuple[torch.Tensor, ...]:
        """(obs, actions, rewards, next_obs, continues) of the rows `idx`, each with up to n
        rewards: row i + j adds its reward (discounted gamma^j) while it is the next step of
        the same stream (it is in the buffer, the step before it did not terminate, and its
        observation is the one that step ended in). `continues` is gamma^k (1 - terminated)
        of the last of the k steps summed: a target is rewards + continues * Q(next_obs)."""
        obs, actions, rewards, next_obs, terminated = self.table[idx].split(self.widths, dim=1)
        rewards, next_obs = rewards.clone(), next_obs.clone()
        continues = gamma * (1.0 - terminated)
        newer = (
            (self.pos - 1 - idx) % self.capacity
            if self.size == self.capacity
            else (self.size - 1 - idx)
        )  # rows written after row i
        running = terminated[:, 0] == 0
        discount = gamma
        for j in range(1, n):
            row_obs, _, row_reward, row_next, row_terminated = self.table[
                (idx + j) % self.capacity
            ].split(self.widths, dim=1)
            follows = running & (newer >= j) & (row_obs == next_obs).all(dim=1)
            step = follows[:, None]
            rewards = torch.where(step, rewards + discount * row_reward, rewards)
            next_obs = torch.where(step, row_next, next_obs)
            continues = torch.where(step, discount * gamma * (1.0 - row_terminated), continues)
            running = follows & (row_terminated[:, 0] == 0)
            discount *= gamma
        return obs, actions, rewards, next_obs, continues

    def state_dict(self) -> dict:
        n = self.size  # clone: torch.save of a slice writes the whole preallocated storage
        state = {name: getattr(self, name)[:n].cpu().clone() for name in self.COLUMNS}
        return state | {"pos": torch.tensor(self.pos)}

    def load_state_dict(self, state: dict) -> None:
        """Restore state_dict(), into a ring of any capacity: where it differs from the saved
        one's, the rows come oldest first (into a smaller ring only the newest), so a resumed
        run may grow or shrink its buffer."""
        n, pos = len(state["obs"]), int(state["pos"])
        rows = {name: state[name] for name in self.COLUMNS}
        if n > self.capacity or (n < self.capacity and pos != n):  # the saved ring had wrapped
            newest = slice(max(n - self.capacity, 0), n)
            rows = {name: torch.cat([t[pos:], t[:pos]])[newest] for name, t in rows.items()}
            n = pos = min(n, self.capacity)
        for name, column in rows.items():
            getattr(self, name)[:n] = column.to(self.table.device)
        self.size = n
        self.pos = pos % self.capacity


class TD3:
    """The learner: acts with exploration noise and updates from its replay buffer."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: TD3Config | None = None,
        seed: int = 0,
        device: torch.device | str = "cpu",
    ):
        self.config = config or TD3Config()
        cfg = self.config
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.device = torch.device(device)
        torch.manual_seed(seed)
        self.generator = torch.Generator().manual_seed(seed)
        if cfg.memory:
            shape = (obs_dim, act_dim, cfg.hidden, cfg.memory, cfg.lstm_units)
            self.actor = MemoryActor(*shape).to(self.device)
            self.critic = MemoryTwinCritic(*shape, cfg.layer_norm).to(self.device)
        else:
            self.actor = Actor(obs_dim, act_dim, cfg.hidden).to(self.device)
            self.critic = TwinCritic(obs_dim, act_dim, cfg.hidden, cfg.layer_norm).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        fused = self.device.type in ("cpu", "cuda")
        self.actor_optimizer = torch.optim.Adam(
            self.actor.parameters(), lr=cfg.actor_lr, fused=fused
        )
        self.critic_optimizer = torch.optim.Adam(
            self.critic.parameters(), lr=cfg.critic_lr, fused=fused
        )
        self.buffer = ReplayBuffer(obs_dim, act_dim, cfg.buffer_size, self.generator, self.device)
        self.updates = 0
        self.start_actor: Actor | None = None  # what `anchor` keeps the actor near

    @torch.no_grad()
    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic action for one observation (evaluation and deployment)."""
        obs = torch.as_tensor(obs, dtype=torch.float32, device=self.device)
        return self.actor(obs[None])[0].cpu().numpy()

    def update(self) -> dict[str, torch.Tensor]:
        """One critic step, and every `policy_delay` steps an actor and target step. The
        losses come back as 0-dim tensors: reading one (`.item()`) waits for a GPU."""
        cfg = self.config
        if cfg.n_step > 1:
            batch = self.buffer.sample_n_step(cfg.batch_size, cfg.n_step, cfg.gamma)
        else:
            obs, actions, rewards, next_obs, terminated = self.buffer.sample(cfg.batch_size)
            batch = obs, actions, rewards, next_obs, cfg.gamma * (1.0 - terminated)
        obs, actions = batch[:2]
        noise = torch.randn(actions.shape, generator=self.generator).to(self.device)
        losses = {"critic_loss": self._critic_step(*batch, noise)}
        self.updates += 1
        if self.updates % cfg.policy_delay == 0:
            actor_learns = self.updates > cfg.critic_warmup
            actor_loss = self._actor_step(obs, actor_learns)
            if actor_learns:
                losses["actor_loss"] = actor_loss
        return losses

    def compile(self) -> None:
        """Run each update as two compiled graphs (torch.compile, fullgraph): the critic step,
        and the actor step with the Polyak averaging, each its forward pass, gradients
        (torch.func) and torch's Adam (functional form, on the optimisers' own state). The
        same arithmetic as the eager update, without its per-op overhead; compiling takes
        seconds (tens with a cold cache), on the first update."""
        for optimizer in (self.actor_optimizer, self.critic_optimizer):
            _init_adam_state(optimizer)
        # Compiled code is cached per function and guarded on the learner it was traced
        # for: a new learner would recompile beside the old ones, up to dynamo's limit.
        # One learner in a process is compiled at a time; another compiled earlier would
        # recompile if used again.
        torch.compiler.reset()
        # On the CPU the graph's kernels are called from generated C++, not Python: 0.92x
        # an update of the fast nets (docs/training.md), for a longer first compile.
        options = {"cpp_wrapper": self.device.type == "cpu"}
        self._critic_step = torch.compile(
            self._compiled_critic_step, fullgraph=True, options=options
        )
        self._actor_step = torch.compile(self._compiled_actor_step, fullgraph=True, options=options)

    def eager(self) -> None:
        """Undo compile(): updates run eagerly again."""
        self.__dict__.pop("_critic_step", None)
        self.__dict__.pop("_actor_step", None)

    def _autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.config.bf16)

    def _critic_loss(self, critic, obs, actions, rewards, next_obs, continues, noise):
        """The sum of the two critics' mean squared errors against the clipped double-Q
        target of the smoothed target policy; `critic` is the module or a functional call;
        `continues` is the discount of the bootstrap, 0 after a terminal step."""
        cfg = self.config
        with self._autocast():
            with torch.no_grad():
                noise = (noise * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
                next_actions = (self.actor_target(next_obs) + noise).clamp(-1.0, 1.0)
                target_q = self.critic_target(next_obs, next_actions).min(dim=0).values
                y = rewards + continues * target_q
            return 2.0 * F.mse_loss(critic(obs, actions), y.expand(2, -1, -1))

    def _actor_loss(self, actor, obs):
        """-Q1 of the actor's actions (plus the anchor's term); `actor` as for _critic_loss."""
        with self._autocast():
            action = actor(obs)
            q = self.critic.q1(obs, action)
            loss = -q.mean()
            if self.start_actor is not None:
                with torch.no_grad():
                    start = self.start_actor(obs)
                distance = F.mse_loss(action, start)
                loss = loss + self.config.anchor * q.abs().mean().detach() * distance
            return loss

    def _polyak(self, nets: list[tuple[nn.Module, nn.Module]]) -> None:
        """Each target a step of tau towards its net: one fused op for every tensor."""
        params = [p for net, _ in nets for p in net.parameters()]
        targets = [p for _, target in nets for p in target.parameters()]
        torch._foreach_lerp_(targets, params, self.config.tau)

    def _critic_step(self, *batch) -> torch.Tensor:
        loss = self._critic_loss(self.critic, *batch)
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_optimizer.step()
        return loss.detach()

    def _actor_step(self, obs, actor_learns: bool) -> torch.Tensor | None:
        loss, nets = None, [(self.critic, self.critic_target)]
        if actor_learns:
            loss = self._actor_loss(self.actor, obs)
            self.actor_optimizer.zero_grad(set_to_none=True)
            loss.backward(inputs=list(self.actor.parameters()))
            self.actor_optimizer.step()
            nets.insert(0, (self.actor, self.actor_target))
            loss = loss.detach()
        with torch.no_grad():
            self._polyak(nets)
        return loss

    @torch.no_grad()  # torch.func.grad differentiates inside it all the same
    def _compiled_critic_step(self, *batch) -> torch.Tensor:
        def loss(params):
            return self._critic_loss(_called_with(self.critic, params), *batch)

        params = dict(self.critic.named_parameters())
        grads, value = grad_and_value(loss)(params)
        _adam(self.critic_optimizer, list(params.values()), list(grads.values()))
        return value

    @torch.no_grad()
    def _compiled_actor_step(self, obs, actor_learns: bool) -> torch.Tensor | None:
        value, nets = None, [(self.critic, self.critic_target)]
        if actor_learns:

            def loss(params):
                return self._actor_loss(_called_with(self.actor, params), obs)

            params = dict(self.actor.named_parameters())
            grads, value = grad_and_value(loss)(params)
            _adam(self.actor_optimizer, list(params.values()), list(grads.values()))
            nets.insert(0, (self.actor, self.actor_target))
        self._polyak(nets)
        return value

    def start_from(self, policy: TD3, source: str | Path) -> None:
        """Begin from `policy`'s actor (loaded from `source`), as the actor and its target;
        the critics stay untrained. ModelError when its shape differs from this learner's."""

        def shape(agent: TD3) -> tuple:
            cfg = agent.config
            units = cfg.lstm_units if cfg.memory else 0
            return agent.obs_dim, agent.act_dim, tuple(cfg.hidden), cfg.memory, units

        if shape(policy) != shape(self):
            raise ModelError(
                f"{source}: actor of (inputs, outputs, hidden, memory, lstm units) "
                f"{shape(policy)}, this run needs {shape(self)}"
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
            "format": LSTM_FORMAT if self.config.memory else TD3_FORMAT,
            "config": json.dumps(dataclasses.asdict(self.config)),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "actor": {name: t.cpu().clone() for name, t in actor.state_dict().items()},
        }

    def training_state(self) -> dict:
        """Everything needed to resume training exactly where it stopped."""
        state = self.policy_state()
        if self.config.memory:
            state["critic"] = _on_cpu(self.critic.state_dict())
            state["critic_target"] = _on_cpu(self.critic_target.state_dict())
            state["critic_optimizer"] = _on_cpu(self.critic_optimizer.state_dict())
        else:  # the layout of files from before the twin module
            state["critic1"], state["critic2"] = self.critic.pair_state()
            state["critic1_target"], state["critic2_target"] = self.critic_target.pair_state()
            state["critic_optimizer"] = _pair_optimizer_state(self.critic_optimizer.state_dict())
        state["actor_target"] = _on_cpu(self.actor_target.state_dict())
        state["actor_optimizer"] = _on_cpu(self.actor_optimizer.state_dict())
        state["buffer"] = self.buffer.state_dict()
        state["updates"] = self.updates
        state["torch_rng"] = self.generator.get_state()
        if self.start_actor is not None:
            state["start_actor"] = _on_cpu(self.start_actor.state_dict())
        return state

    def load_training_state(self, state: dict) -> None:
        """Resume from training_state(); ModelError when it learned with another layer_norm
        or action_repeat (what its critics' values mean)."""
        saved_config = json.loads(state["config"])
        saved = saved_config.get("layer_norm", False)  # older files: none
        if saved != self.config.layer_norm:
            saved, mine = str(saved).lower(), str(self.config.layer_norm).lower()
            raise ModelError(
                f"its critics learned with layer_norm {saved}, this run's with {mine}: "
                f"resume with layer_norm:={saved}"
            )
        saved = saved_config.get("memory", 0)
        if saved != self.config.memory:
            raise ModelError(
                f"it learned with a memory of {saved} steps, this run's is {self.config.memory}"
            )
        saved = saved_config.get("action_repeat", 1)
        if saved != self.config.action_repeat:
            raise ModelError(
                f"it learned with action_repeat {saved}, this run's is "
                f"{self.config.action_repeat}: resume with action_repeat:={saved}"
            )
        self.actor.load_state_dict(state["actor"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        if self.config.memory:
            self.critic.load_state_dict(state["critic"])
            self.critic_target.load_state_dict(state["critic_target"])
            self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        else:
            self.critic.load_pair_state(state["critic1"], state["critic2"])
            self.critic_target.load_pair_state(state["critic1_target"], state["critic2_target"])
            self.critic_optimizer.load_state_dict(_twin_optimizer_state(state["critic_optimizer"]))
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
        if state.get("format") not in (TD3_FORMAT, LSTM_FORMAT):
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


def _called_with(module: nn.Module, params: dict):
    """`module` as a function of its inputs, with `params` in place of its parameters."""
    return lambda *inputs: functional_call(module, params, inputs)


def _init_adam_state(optimizer: torch.optim.Adam) -> None:
    """The state Adam creates at its first step, created now (a compiled step reads it)."""
    for group in optimizer.param_groups:
        for p in group["params"]:
            if p not in optimizer.state or not optimizer.state[p]:
                optimizer.state[p] = {
                    "step": torch.tensor(0.0, device=p.device),
                    "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
                    "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
                }


def _adam(optimizer: torch.optim.Adam, params: list, grads: list) -> None:
    """One step of torch's Adam on `optimizer`'s state, in its functional form (no Python
    hooks, so a compiled graph holds it)."""
    (group,) = optimizer.param_groups
    states = [optimizer.state[p] for p in params]
    adam(
        params,
        grads,
        [state["exp_avg"] for state in states],
        [state["exp_avg_sq"] for state in states],
        [],
        [state["step"] for state in states],
        foreach=True,
        capturable=True,  # the step count stays a tensor: no .item() in the graph
        amsgrad=False,
        has_complex=False,
        beta1=group["betas"][0],
        beta2=group["betas"][1],
        lr=group["lr"],
        weight_decay=group["weight_decay"],
        eps=group["eps"],
        maximize=False,
    )


def _on_cpu(state):
    """A (nested) state dict with every tensor copied to the CPU, as files keep them."""
    if isinstance(state, torch.Tensor):
        return state.detach().cpu().clone()
    if isinstance(state, dict):
        return {key: _on_cpu(value) for key, value in state.items()}
    if isinstance(state, list):
        return [_on_cpu(value) for value in state]
    return state


CRITIC_TENSORS = 6  # a Critic's parameters: fc1, fc2, out weights and biases


def _pair_optimizer_state(twin: dict) -> dict:
    """The twin critic's Adam state in the checkpoint layout: the two critics' parameters as
    12 separate ones (critic1's, then critic2's), as before the twin module."""
    per_param = {}
    for index, state in twin["state"].items():
        for i in range(2):
            per_param[index + i * CRITIC_TENSORS] = {
                key: value if key == "step" else value[i] for key, value in state.items()
            }
    groups = [group | {"params": list(range(2 * CRITIC_TENSORS))} for group in twin["param_groups"]]
    return _on_cpu({"state": per_param, "param_groups": groups})


def _twin_optimizer_state(pair: dict) -> dict:
    """The inverse of _pair_optimizer_state: 12 parameters' Adam state stacked into 6."""
    state = {}
    for index in range(CRITIC_TENSORS):
        first, second = pair["state"].get(index), pair["state"].get(index + CRITIC_TENSORS)
        if first is None or second is None:
            continue  # no step taken yet
        state[index] = {
            key: value if key == "step" else torch.stack([value, second[key]])
            for key, value in first.items()
        }
    groups = [group | {"params": list(range(CRITIC_TENSORS))} for group in pair["param_groups"]]
    return {"state": state, "param_groups": groups}
