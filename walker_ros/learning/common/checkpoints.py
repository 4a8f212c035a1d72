"""Torch files of policies and checkpoints: written atomically, read with weights_only (no
code is unpickled), a ModelError for a file that is missing or not one."""

from __future__ import annotations

from pathlib import Path

import torch

from walker_ros.errors import ModelError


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


def training_record(path: str | Path) -> dict:
    """What a shipped policy file says of its training (env steps, wall_s), if anything."""
    return dict(load_tensors(path).get("record", {}))
