"""The evolved network's deployed act and its `.npz` (ga.npz): numpy alone, so a policy node
runs it without the learner (walker_ros.learning.evolution). No ROS."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from walker_ros.deployment.npz import write_npz
from walker_ros.errors import ModelError

FORMAT = "walker_ros.evolved/1"  # the deployed file's kind, checked on load


class TanhNet:
    """obs -> tanh layers -> tanh action, its weights and biases one flat float32 vector."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        self.sizes = (obs_dim, *hidden, act_dim)
        self.shapes = [(n_in, n_out) for n_in, n_out in zip(self.sizes, self.sizes[1:])]
        self.size = sum(n_in * n_out + n_out for n_in, n_out in self.shapes)

    def initial(self, rng: np.random.Generator) -> np.ndarray:
        """Glorot-uniform weights, zero biases."""
        parts = []
        for n_in, n_out in self.shapes:
            limit = np.sqrt(6.0 / (n_in + n_out))
            parts += [rng.uniform(-limit, limit, n_in * n_out), np.zeros(n_out)]
        return np.concatenate(parts).astype(np.float32)

    def layers(self, params: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        out, start = [], 0
        for n_in, n_out in self.shapes:
            weight = params[start : start + n_in * n_out].reshape(n_in, n_out)
            start += n_in * n_out
            out.append((weight, params[start : start + n_out]))
            start += n_out
        return out


class EvolvedPolicy:
    """The deployed act: `policy(obs) -> action` for one network's parameters."""

    def __init__(self, net: TanhNet, params: np.ndarray):
        if params.shape != (net.size,):
            raise ValueError(f"{params.shape[0]} parameters, the network has {net.size}")
        self.net = net
        self.params = np.asarray(params, dtype=np.float32)
        self._layers = net.layers(self.params)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        for weight, bias in self._layers:
            x = np.tanh(x @ weight + bias)
        return x

    def __reduce__(self):  # picklable for the evaluator and Ray without its views
        return EvolvedPolicy, (self.net, self.params)

    def save(self, path: str | Path, **record) -> None:
        """An npz with the layout, the parameters and `record` (JSON), written atomically."""
        meta = json.dumps({"format": FORMAT, "sizes": self.net.sizes, **record})
        write_npz(Path(path), {"params": self.params, "meta": np.array(meta)})

    @staticmethod
    def record(path: str | Path) -> dict:
        """What the file says of its training (generation, env_steps, wall_s, ...)."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
        return {k: v for k, v in meta.items() if k not in ("format", "sizes")}

    @classmethod
    def load(cls, path: str | Path) -> EvolvedPolicy:
        """ModelError for a file that is not an evolved policy (another learner's included)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta, params = json.loads(str(data["meta"])), data["params"]
        except KeyError:  # an npz or a zip (a torch file) without the layout: another learner's
            raise ModelError(f"{path}: not a walker_ros evolved (ga) policy") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
            raise ModelError(f"{path}: not a walker_ros evolved (ga) policy ({err})") from None
        if meta.get("format") != FORMAT:
            raise ModelError(f"{path}: not a walker_ros evolved (ga) policy")
        sizes = meta["sizes"]
        try:
            return cls(TanhNet(sizes[0], sizes[-1], tuple(sizes[1:-1])), params)
        except ValueError as err:
            raise ModelError(f"{path}: {err}") from None
