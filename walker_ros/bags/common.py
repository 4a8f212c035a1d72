"""What every bag job shares: the error users see, the message definitions, output files."""

from __future__ import annotations

from functools import cache
from pathlib import Path

from rosbags.typesys import Stores, get_typestore

STEP_NS = 20_000_000  # one physics step of the sim: contract.stamp() advances by this
OUTCOME_TERMINATES = {"fell": (True, False), "finished": (True, False), "time_limit": (False, True)}


class BagError(Exception):
    """A bag the user pointed at cannot be used (missing, exists already, not a walker bag)."""


@cache
def typestore():
    """The Jazzy message definitions: what the recorder writes into every bag."""
    return get_typestore(Stores.ROS2_JAZZY)


def with_suffix(out: str | Path, suffix: str) -> Path:
    """`out`, with `suffix` appended unless it ends in it already (what the verbs write to)."""
    target = Path(out)
    return target if target.suffix == suffix else target.with_name(target.name + suffix)


def new_file(out: str | Path, suffix: str, overwrite: bool) -> Path:
    target = with_suffix(out, suffix)
    if target.exists() and not overwrite:
        raise BagError(f"{target} exists already (pass --overwrite to replace it)")
    if not target.parent.is_dir():
        raise BagError(f"folder {target.parent} does not exist")
    return target
