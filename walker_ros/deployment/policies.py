"""Every learner's deployed form, `act(obs) -> action`, loaded by name. No ROS: the policy
nodes and the evaluation both come here, so they run the very same function."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from walker_ros.contract import Act
from walker_ros.deployment.models import model_path
from walker_ros.errors import ModelError

POLICIES = ("td3", "lstm", "qlearning", "mc", "ga", "dqn", "random", "onnx")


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
    if policy == "onnx" or str(model or "").endswith(".onnx"):
        from walker_ros.deployment.onnx_policy import load_onnx

        if not model:
            raise ModelError("the onnx policy needs a model file (--model / -p model:=F.onnx)")
        return load_onnx(model)
    path = model_path(policy, model)
    if policy in ("td3", "lstm"):
        import torch

        from walker_ros.learning.td3.td3 import TD3, deployed

        torch.set_num_threads(1)
        agent = TD3.load_policy(path)
        if policy == "td3" and agent.config.memory:
            raise ModelError(f"{path}: a TD3 with memory: run it with lstm_policy (--policy lstm)")
        if policy == "lstm" and not agent.config.memory:
            raise ModelError(f"{path}: a TD3 without memory: run it with td3_policy (--policy td3)")
        try:
            return deployed(agent)
        except ModelError as err:
            raise ModelError(f"{path}: {err}") from None
    if policy == "dqn":
        from walker_ros.learning.dqn.dqn import GreedyPolicy

        return GreedyPolicy.load(path)
    if policy == "ga":
        from walker_ros.learning.evolution.evolution import EvolvedPolicy

        return EvolvedPolicy.load(path)
    from walker_ros.learning.tabular.tabular import MonteCarlo, QLearning

    if policy == "qlearning":
        return QLearning.load(path).act
    return MonteCarlo.load(path).act
