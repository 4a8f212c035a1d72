"""The torch learners' deployed acts in numpy, and the `.npz` files they run from. No ROS, no
torch: a policy node runs TD3, TD3 with an LSTM and the DQN from a `.npz` with numpy alone.

A deployed file is an `.npz` (read with `allow_pickle=False`) of the actor's (or the DQN's
net's) float32 weights under their torch names and layout ([out, in]), and `meta`: a JSON
string with the kind (td3, lstm, dqn), the sizes, how the act is fed and how often it decides,
and the training record its `.pt` carries. The trainer writes one beside every policy `.pt`
(walker_ros.learning.common.checkpoints.save_policy); tools/export_deployed.py writes one from
a `.pt`. The math is the one training evaluates with (`DeployedPolicy.from_state` of the live
agent), on the same float32 weights: a `.npz` acts bit for bit as its `.pt`.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from walker_ros.contract import Act
from walker_ros.deployment.npz import write_npz
from walker_ros.deployment.torch_files import load_tensors
from walker_ros.errors import ModelError
from walker_ros.robot.action_repeat import RepeatAct
from walker_ros.robot.command_history import CommandHistory, HistoryAct
from walker_ros.robot.memory import MemoryAct

DEPLOYED_FORMAT = "walker_ros.deployed/1"  # the .npz's kind, checked on load
# The .pt files' kinds (what the learners write), by the deployed kind they become.
TORCH_FORMATS = {"td3": "walker_ros.td3/1", "lstm": "walker_ros.lstm/1", "dqn": "walker_ros.dqn/1"}
KINDS = ("td3", "lstm", "dqn")
NOT_MINE = {"td3": "not a walker_ros TD3 model", "lstm": "not a walker_ros TD3 model"}
NOT_MINE["dqn"] = "not a walker_ros DQN policy"
MLP = ("fc1", "fc2", "out")


def as_arrays(tensors: Mapping) -> dict[str, np.ndarray]:
    """A state dict's tensors (torch's or numpy's) as float32 numpy arrays."""
    out = {}
    for name, t in tensors.items():
        if hasattr(t, "detach"):  # a torch tensor, without importing torch
            t = t.detach().cpu().numpy()
        out[name] = np.asarray(t, dtype=np.float32)
    return out


def observation_dim(input_dim: int, memory: int, act_dim: int) -> int:
    """The observation's size inside an input of `input_dim` with a window of `memory`."""
    obs_dim, rest = divmod(input_dim - memory * act_dim, memory + 1)
    if rest or obs_dim < 1:
        raise ValueError(f"an input of {input_dim} values holds no window of {memory} steps")
    return obs_dim


class NumpyActor:
    """TD3's actor (fc1, fc2, out; ReLU, ReLU, tanh) for one observation at a time: torch's
    per-call overhead makes it several times slower at batch size 1. `weights`: its state dict
    as arrays."""

    def __init__(self, weights: Mapping[str, np.ndarray]):
        self.layers = [(weights[f"{n}.weight"].T.copy(), weights[f"{n}.bias"].copy()) for n in MLP]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        (w1, b1), (w2, b2), (w3, b3) = self.layers
        h = np.maximum(np.asarray(obs, dtype=np.float32) @ w1 + b1, 0.0)
        h = np.maximum(h @ w2 + b2, 0.0)
        return np.tanh(h @ w3 + b3)


class NumpyMemoryActor:
    """TD3's actor with memory (an LSTM over the window, then the MLP of the observation and
    its last output) for one input at a time. `weights`: the actor net's state dict
    (lstm.input, lstm.hidden, fc1, fc2, out) as arrays."""

    def __init__(self, weights: Mapping[str, np.ndarray], obs_dim: int, memory: int):
        weights = {k: t.astype(np.float32) for k, t in weights.items()}
        self.obs_dim, self.memory = obs_dim, memory
        self.w_ih, self.w_hh = weights["lstm.input.weight"].T, weights["lstm.hidden.weight"].T
        self.b = weights["lstm.input.bias"]
        self.layers = [(weights[f"{n}.weight"].T, weights[f"{n}.bias"]) for n in MLP]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float32)
        obs, window = x[: self.obs_dim], x[self.obs_dim :].reshape(self.memory, -1)
        units = self.w_hh.shape[0]
        h = c = np.zeros(units, dtype=np.float32)
        for step in window:  # gates: input, forget, cell, output
            i, f, g, o = np.split(step @ self.w_ih + h @ self.w_hh + self.b, 4)
            c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(g)
            h = _sigmoid(o) * np.tanh(c)
        (w1, b1), (w2, b2), (w3, b3) = self.layers
        z = np.maximum(np.concatenate([obs, h]) @ w1 + b1, 0.0)
        z = np.maximum(z @ w2 + b2, 0.0)
        return np.tanh(z @ w3 + b3)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-x))


class GreedyPolicy:
    """The DQN's deployed act: each joint's best bin, for one observation at a time. `state`:
    {"net": the branching net's state dict, "bins", "joints"} (the DQN's policy_state)."""

    def __init__(self, state: Mapping):
        net = as_arrays(state["net"])
        self.bins = np.linspace(-1.0, 1.0, int(state["bins"]), dtype=np.float32)
        self.joints = int(state["joints"])
        self.layers = [
            (net[f"trunk.{i}.weight"].T.copy(), net[f"trunk.{i}.bias"].copy()) for i in (0, 2)
        ]
        self.advantage = (net["advantage.weight"].T.copy(), net["advantage.bias"])
        # The value adds the same to every bin of a joint: the greedy bins need only advantages.

    def bin_indices(self, obs: np.ndarray) -> np.ndarray:
        h = np.asarray(obs, dtype=np.float32)
        for weight, bias in self.layers:
            h = np.maximum(h @ weight + bias, 0.0)
        weight, bias = self.advantage
        return (h @ weight + bias).reshape(self.joints, -1).argmax(axis=1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.bins[self.bin_indices(obs)]

    @classmethod
    def load(cls, path: str | Path) -> GreedyPolicy:
        """From a DQN `.npz` or `.pt`; ModelError for any other file."""
        return load_deployed("dqn", path).act()


@dataclass
class DeployedPolicy:
    """A deployed file's contents: `meta` (kind, sizes, repeat, record) and the weights."""

    meta: dict
    weights: dict[str, np.ndarray]
    source: str = "policy"

    @property
    def kind(self) -> str:
        return self.meta["kind"]

    @property
    def record(self) -> dict:
        """What the file says of its training (env steps, wall_s), if anything."""
        return dict(self.meta.get("record", {}))

    @classmethod
    def from_state(cls, state: Mapping, source: str | Path = "policy") -> DeployedPolicy:
        """From a learner's policy_state() (a `.pt`'s contents); ModelError for another
        learner's or a malformed one."""
        kinds = {fmt: kind for kind, fmt in TORCH_FORMATS.items()}
        kind = kinds.get(state.get("format"))
        if kind is None:
            raise ModelError(f"{source}: not a walker_ros TD3 or DQN policy")
        try:
            if kind == "dqn":
                weights = as_arrays(state["net"])
                meta = {
                    "input_dim": int(weights["trunk.0.weight"].shape[1]),
                    "act_dim": int(state["joints"]),
                    "hidden": [int(weights[f"trunk.{i}.weight"].shape[0]) for i in (0, 2)],
                    "bins": int(state["bins"]),
                    "joints": int(state["joints"]),
                    "repeat": 1,
                }
            else:
                config = json.loads(state["config"])
                weights = as_arrays(state["actor"])
                if kind == "lstm":  # MemoryActor's net
                    weights = {k.removeprefix("net."): t for k, t in weights.items()}
                input_dim, act_dim = int(state["obs_dim"]), int(state["act_dim"])
                memory = int(config.get("memory", 0))
                meta = {
                    "input_dim": input_dim,
                    "act_dim": act_dim,
                    "hidden": [int(h) for h in config["hidden"]],
                    "memory": memory,
                    "repeat": int(config.get("decide_every", 0) or config.get("action_repeat", 1)),
                }
                if memory:
                    meta["obs_dim"] = observation_dim(input_dim, memory, act_dim)
                    meta["lstm_units"] = int(config.get("lstm_units", 64))
                else:
                    meta["command_history"] = _history_length(input_dim)
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise ModelError(f"{source}: {kind} model does not match: {err}") from None
        record = json.loads(json.dumps(dict(state.get("record", {})), default=_plain))
        meta = {"format": DEPLOYED_FORMAT, "kind": kind, **meta, "record": record}
        return cls(meta, weights, str(source))

    def save(self, path: str | Path) -> Path:
        """Write the `.npz` atomically: a crash leaves the old file or the new one."""
        path = Path(path)
        write_npz(path, {"meta": np.array(json.dumps(self.meta)), **self.weights})
        return path

    @classmethod
    def load(cls, path: str | Path) -> DeployedPolicy:
        """Read a deployed `.npz`; ModelError when missing, corrupt or not one."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: model file not found")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
            meta = json.loads(str(arrays.pop("meta")))
        except KeyError:  # an npz without the layout: another learner's (ga, tabular)
            raise ModelError(f"{path}: not a walker_ros deployed (td3, lstm, dqn) policy") from None
        except (OSError, ValueError, TypeError, EOFError, zipfile.BadZipFile) as err:
            raise ModelError(f"{path}: cannot read model file ({type(err).__name__})") from None
        if not isinstance(meta, dict) or meta.get("format") != DEPLOYED_FORMAT:
            raise ModelError(f"{path}: not a walker_ros deployed (td3, lstm, dqn) policy")
        if meta.get("kind") not in KINDS:
            raise ModelError(f"{path}: a deployed policy of unknown kind {meta.get('kind')!r}")
        weights = {name: a for name, a in arrays.items() if a.dtype == np.float32}
        if len(weights) != len(arrays):
            raise ModelError(f"{path}: deployed weights must be float32 arrays")
        return cls(meta, weights, str(path))

    def act(self) -> Act:
        """The act as it runs on the robot, one observation at a time: fed what it learned
        from (its last commands, or with memory its window), deciding every repeat-th step.
        ModelError when the weights do not fit the sizes, or the input fits neither."""
        try:
            return self._act()
        except (KeyError, TypeError, ValueError) as err:
            raise ModelError(f"{self.source}: {self.kind} model does not match: {err}") from None

    def _act(self) -> Act:
        meta, weights = self.meta, self.weights
        hidden, out = [int(h) for h in meta["hidden"]], int(meta["act_dim"])
        if self.kind == "dqn":
            out = int(meta["joints"]) * int(meta["bins"])
            shapes = _mlp_shapes(int(meta["input_dim"]), hidden, out, ("trunk.0", "trunk.2"))
            _check(weights, shapes | _mlp_shapes(hidden[1], [], out, ("advantage",)))
            state = {"net": weights, "bins": meta["bins"], "joints": meta["joints"]}
            return GreedyPolicy(state)
        if self.kind == "lstm":
            obs_dim, memory = int(meta["obs_dim"]), int(meta["memory"])
            units = int(meta["lstm_units"])
            shapes = _mlp_shapes(obs_dim + units, hidden, out, MLP)
            shapes["lstm.input.weight"] = (4 * units, obs_dim + out)
            shapes["lstm.input.bias"] = (4 * units,)
            shapes["lstm.hidden.weight"] = (4 * units, units)
            _check(weights, shapes)
            act = MemoryAct(NumpyMemoryActor(weights, obs_dim, memory), memory, obs_dim)
        else:
            input_dim = int(meta["input_dim"])
            _check(weights, _mlp_shapes(input_dim, hidden, out, MLP))
            try:
                length = CommandHistory.length_for(input_dim)
            except ValueError as err:
                raise ModelError(f"{self.source}: {err}") from None
            actor = NumpyActor(weights)
            act = HistoryAct(actor, length) if length else actor
        repeat = int(meta.get("repeat", 1))
        return RepeatAct(act, repeat) if repeat > 1 else act


def _history_length(input_dim: int) -> int | None:
    """How many commands a TD3 with `input_dim` inputs reads (None: its input fits none)."""
    try:
        return CommandHistory.length_for(input_dim)
    except ValueError:
        return None


def _mlp_shapes(inputs: int, hidden: list[int], out: int, names) -> dict[str, tuple]:
    sizes = [inputs, *hidden, out]
    shapes = {}
    for name, n_in, n_out in zip(names, sizes, sizes[1:]):
        shapes[f"{name}.weight"], shapes[f"{name}.bias"] = (n_out, n_in), (n_out,)
    return shapes


def _check(weights: Mapping[str, np.ndarray], shapes: Mapping[str, tuple]) -> None:
    for name, shape in shapes.items():
        if name not in weights:
            raise ValueError(f"no {name}")
        if weights[name].shape != shape:
            raise ValueError(f"{name} is {list(weights[name].shape)}, its sizes say {list(shape)}")


def _plain(value):
    """A tensor or numpy scalar in a record, as JSON takes it."""
    return value.item() if hasattr(value, "item") else str(value)


def load_deployed(policy: str, path: str | Path) -> DeployedPolicy:
    """The deployed policy in a file: a `.npz` with numpy alone, any other file as a torch
    `.pt` (torch is imported then). ModelError when it is missing, corrupt or not `policy`'s
    kind (td3, lstm or dqn), each one line naming the file."""
    path = Path(path)
    if path.suffix == ".npz":
        deployed = DeployedPolicy.load(path)
    else:
        state = load_tensors(path)
        if state.get("format") not in TORCH_FORMATS.values():
            raise ModelError(f"{path}: {NOT_MINE[policy]}")
        deployed = DeployedPolicy.from_state(state, path)
    kind = deployed.kind
    if policy == "td3" and kind == "lstm":
        raise ModelError(f"{path}: a TD3 with memory: run it with lstm_policy (--policy lstm)")
    if policy == "lstm" and kind == "td3":
        raise ModelError(f"{path}: a TD3 without memory: run it with td3_policy (--policy td3)")
    if (kind == "dqn") != (policy == "dqn"):
        raise ModelError(f"{path}: {NOT_MINE[policy]}")
    return deployed


def training_record(path: str | Path) -> dict:
    """What a policy file (a deployed `.npz` or a `.pt`) says of its training (env steps,
    wall_s), if anything."""
    if Path(path).suffix == ".npz":
        return DeployedPolicy.load(path).record
    return dict(load_tensors(path).get("record", {}))


def write_deployed(state: Mapping, pt_path: str | Path) -> Path:
    """The `.npz` beside a policy `.pt` (same name), from the state the `.pt` holds."""
    return DeployedPolicy.from_state(state, pt_path).save(Path(pt_path).with_suffix(".npz"))
