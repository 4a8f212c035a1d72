"""Torch files of policies and checkpoints: written atomically, read with weights_only (no
code is unpickled, walker_ros.deployment.torch_files), a ModelError for a file that is missing
or not one. A policy file comes with its deployed `.npz` beside it (save_policy)."""

from __future__ import annotations

from pathlib import Path

import torch

from walker_ros.deployment.numpy_policies import training_record, write_deployed
from walker_ros.deployment.torch_files import load_tensors


def save_tensors(state: dict, path: str | Path) -> None:
    """Write atomically: a crash leaves the old file or the new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def save_policy(state: dict, path: str | Path) -> None:
    """A policy's `.pt` (`state`: a learner's policy_state(), its record too) and the `.npz`
    of the same name beside it, which a policy node runs with numpy alone."""
    save_tensors(state, path)
    write_deployed(state, path)


__all__ = ["load_tensors", "save_policy", "save_tensors", "training_record"]
