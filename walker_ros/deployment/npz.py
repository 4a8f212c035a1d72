"""Model and checkpoint `.npz` files: written atomically, read without pickles. numpy alone."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from walker_ros.errors import ModelError


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write arrays to `path` through a temporary file and os.replace."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with tmp.open("wb") as file:
            np.savez(file, **arrays)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def read_npz(path: Path, kind: str) -> dict[str, np.ndarray]:
    """Every array of an `.npz` read with `allow_pickle=False`; ModelError (one line) if not."""
    if not path.is_file():
        raise ModelError(f"{path}: {kind} file not found")
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise ModelError(f"{path}: not an .npz {kind} file")
        with loaded:
            return {name: loaded[name] for name in loaded.files}
    except ModelError:
        raise
    except Exception as err:  # zipfile, OSError, ValueError (pickled arrays), ...
        raise ModelError(f"{path}: cannot read {kind} file ({type(err).__name__})") from None
