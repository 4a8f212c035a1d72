"""Every learner's deployed form, `act(obs) -> action`, loaded by name. No ROS: the policy
nodes and the evaluation both come here, so they run the very same function."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from walker_ros.models import default_model

Act = Callable[[np.ndarray], np.ndarray]
POLICIES = ("td3", "qlearning", "mc", "random")


def load_act(policy: str, model: str | Path | None = None, seed: int = 0) -> Act:
    """The act function of `policy`; `model` defaults to the file shipped in the package.

    Raises walker_ros.agents.errors.ModelError for a missing, corrupt or mismatched file.
    """
    if policy == "random":
        rng = np.random.default_rng(seed)
        return lambda obs: rng.uniform(-1.0, 1.0, 4).astype(np.float32)
    path = Path(model) if model else default_model(policy)
    if policy == "td3":
        import torch

        from walker_ros.agents.td3 import TD3

        torch.set_num_threads(1)
        return TD3.load_policy(path).predict
    from walker_ros.agents.tabular import MonteCarlo, QLearning

    if policy == "qlearning":
        return QLearning.load(path).act
    if policy == "mc":
        return MonteCarlo.load(path).act
    raise ValueError(f"unknown policy {policy!r}; choose from {POLICIES}")
