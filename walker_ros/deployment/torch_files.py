"""Torch files of policies and checkpoints, read with weights_only (no code is unpickled): a
ModelError for a file that is missing or not one. torch is imported only when one is read, so
a policy node that runs a `.npz` never loads it."""

from __future__ import annotations

from pathlib import Path

from walker_ros.errors import ModelError


def load_tensors(path: str | Path) -> dict:
    """Load a torch file without unpickling code; ModelError when missing or corrupt, or
    where torch is not installed."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: model file not found")
    try:
        import torch
    except ImportError:
        raise ModelError(
            f"{path}: reading a torch file needs torch: run its .npz "
            "(tools/export_deployed.py writes one)"
        ) from None
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:  # torch raises many types for a corrupt file
        raise ModelError(f"{path}: cannot read model file ({type(err).__name__})") from None
    if not isinstance(state, dict):
        raise ModelError(f"{path}: not a walker_ros model file")
    return state
