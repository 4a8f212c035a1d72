"""What the CPU can do, read at run time: its name and whether it has native bf16 matrix
arithmetic (AMX or AVX-512 BF16), which decides the precision TD3 trains in."""

from __future__ import annotations

import platform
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


def native_bf16(flags: str | None = None) -> bool:
    """True when the CPU multiplies bf16 matrices natively (else autocast emulates it, slowly)."""
    present = set((_cpuinfo().get("flags", "") if flags is None else flags).split())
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
