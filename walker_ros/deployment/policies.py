"""Every learner's deployed form, `act(obs) -> action`, loaded by name. No ROS and no torch:
the policy nodes and the evaluation both come here, so they run the very same function, in
numpy (onnxruntime for a `.onnx`); only a torch `.pt` given as the model imports torch."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from walker_ros.contract import Act
from walker_ros.deployment.evolved import EvolvedPolicy
from walker_ros.deployment.models import model_path
from walker_ros.deployment.numpy_policies import load_deployed
from walker_ros.deployment.tabular import MONTE_CARLO_FORMAT, QLEARNING_FORMAT, load_tabular
from walker_ros.errors import ModelError

POLICIES = ("td3", "lstm", "qlearning", "mc", "ga", "dqn", "random", "onnx")


def runs_onnx(policy: str, model: str | Path | None) -> bool:
    """Whether load_act runs `model` with onnxruntime: the onnx policy, or any `.onnx` file."""
    return policy == "onnx" or str(model or "").endswith(".onnx")


def load_act(policy: str, model: str | Path | None = None, seed: int = 0) -> Act:
    """The act function of `policy`; `model` is a file or a shipped name (models.model_path).
    A `.onnx` file runs with onnxruntime whatever the learner (`onnx`: such a file, required);
    `random` takes no model.

    Raises ValueError for an unknown policy and walker_ros.errors.ModelError for a missing,
    corrupt or mismatched file; each message names what exists.
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}: choose from {', '.join(POLICIES)}")
    if policy == "random":
        if model:
            raise ModelError(
                f"the random policy takes no model, got {model}: run a model with "
                "td3_policy -p model:=FILE (a .onnx file too)"
            )
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(-1.0, 1.0, 4).astype(np.float32)
    if runs_onnx(policy, model):
        from walker_ros.deployment.onnx_policy import load_onnx

        if not model:
            raise ModelError("the onnx policy needs a model file (--model / -p model:=F.onnx)")
        return load_onnx(model)
    path = model_path(policy, model)
    if policy in ("td3", "lstm", "dqn"):  # numpy alone for a .npz; a .pt imports torch
        return load_deployed(policy, path).act()
    if policy == "ga":
        return EvolvedPolicy.load(path)
    return load_tabular(path, QLEARNING_FORMAT if policy == "qlearning" else MONTE_CARLO_FORMAT)
