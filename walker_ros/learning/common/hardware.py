"""What the machine can do, read at run time: the CPU's name and whether it has native bf16
matrix arithmetic (AMX or AVX-512 BF16), which decides the precision TD3 trains in; a C++
compiler for torch.compile; a CUDA GPU."""

from __future__ import annotations

import os
import platform
import shutil
from functools import cache
from pathlib import Path

BF16_FLAGS = ("amx_bf16", "avx512_bf16")


@cache
def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo (empty where there is none)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {}
    fields = {}
    for line in text.split("\n\n")[0].splitlines():
        key, _, value = line.partition(":")
        fields[key.strip()] = value.strip()
    return fields


def cpu_name() -> str:
    return _cpuinfo().get("model name") or platform.processor() or platform.machine()


def cpu_flags() -> set[str]:
    """The CPU's feature flags (/proc/cpuinfo; empty where there is none)."""
    return set(_cpuinfo().get("flags", "").split())


def native_bf16(flags: str | None = None) -> bool:
    """True when the CPU multiplies bf16 matrices natively (else autocast emulates it, slowly)."""
    present = cpu_flags() if flags is None else set(flags.split())
    return any(flag in present for flag in BF16_FLAGS)


PRECISIONS = ("auto", "fp32", "bf16")


def choose_precision(choice: str = "auto", flags: str | None = None) -> str:
    """'bf16' or 'fp32': `choice` itself, or for 'auto' bf16 exactly where it is native."""
    if choice not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, not {choice!r}")
    if choice != "auto":
        return choice
    return "bf16" if native_bf16(flags) else "fp32"


def precision_reason(precision: str, flags: str | None = None) -> str:
    """Why this precision, in words, for logs and run records."""
    native = native_bf16(flags)
    if precision == "bf16":
        return "native bf16" if native else "bf16 asked for; emulated on this CPU, slow"
    return "fp32: no native bf16 on this CPU" if not native else "fp32 asked for"


CPP_COMPILERS = ("g++", "c++", "clang++")


def cpp_compiler() -> str | None:
    """The C++ compiler torch.compile would build CPU kernels with, if there is one."""
    names = [os.environ["CXX"]] if os.environ.get("CXX") else CPP_COMPILERS
    return next((path for name in names if (path := shutil.which(name))), None)


def choose_compile(wanted: bool) -> tuple[bool, str]:
    """Whether TD3's updates run compiled (torch.compile), and why, in words: where asked for
    and a C++ compiler is there to build the CPU kernels with."""
    if not wanted:
        return False, "eager (compile:=true compiles them)"
    if cpp_compiler() is None:
        return False, "eager: no C++ compiler for torch.compile (g++, clang++ or $CXX)"
    return True, "compiled: the first ones compile, and a stop meanwhile waits for them"


def choose_device(choice: str = "auto"):
    """The torch.device to learn on: for 'auto' CUDA when torch sees a GPU, else the CPU;
    or the device named ('cpu', 'cuda', 'cuda:1'). ValueError for any other."""
    import torch  # here: the trainer node reads this module's choices without torch

    if choice == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(choice)
    except RuntimeError as err:
        raise ValueError(f"device must be auto, cpu, cuda or cuda:N, not {choice!r}") from err
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {choice!r}: torch sees no CUDA GPU here")
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"device must be auto, cpu, cuda or cuda:N, not {choice!r}")
    return device


def device_name(device) -> str:
    """The GPU's or the CPU's name, for logs and run records."""
    import torch

    return torch.cuda.get_device_name(device) if device.type == "cuda" else cpu_name()
