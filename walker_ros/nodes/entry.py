"""The executables' entry points: SIGINT/SIGTERM are handled from the first line on, before the
node modules import rclpy, numpy or torch, so a stop during start-up is a clean exit too."""

from __future__ import annotations

import gc
import importlib
from collections.abc import Callable
from functools import partial

from walker_ros.executables import EXECUTABLES
from walker_ros.nodes import stopping


def start(name: str, args: list[str] | None = None) -> int:
    """Run the executable `name` (EXECUTABLES); stopped before its node exists: exit code 0."""
    stopping.install()
    try:
        module, function = EXECUTABLES[name].split(":")
        return getattr(importlib.import_module(module), function)(args)
    except KeyboardInterrupt:
        return 0
    except Exception:
        if stopping.interrupted():
            return 0  # what a library made of the KeyboardInterrupt (numpy: an ImportError)
        raise
    finally:
        stopping.requested()  # no more KeyboardInterrupts: the exit is under way
        # The interpreter's last garbage collections skip what is frozen: with torch loaded
        # they took 1 s of the exit on this machine; memory goes back to the OS all the same.
        gc.freeze()


def __getattr__(name: str) -> Callable[[], int]:
    """`sim`, `td3_policy`, ...: the console scripts' functions (setup.py points them here)."""
    if name not in EXECUTABLES:
        raise AttributeError(name)
    return partial(start, name)
