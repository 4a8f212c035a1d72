"""Average the actor weights of a run's snapshots into one TD3 policy file (stochastic weight
averaging, Izmailov et al. 2018): by default the Polyak-averaged actors (`target_N.pt`) from
`--from-step` on. The result is a policy file like any snapshot: `td3_policy -p model:=FILE`,
`walker-ros evaluate --model FILE` and the ONNX export take it. docs/models.md says where the
hardcore model uses it. Not a test.

Usage: python tools/average_snapshots.py RUN/snapshots --from-step 500000 [--to-step N]
       [--kind target|actor|both] --out averaged.pt
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from walker_ros.errors import ModelError
from walker_ros.learning.common.checkpoints import load_tensors, save_policy

SNAPSHOT = re.compile(r"(?P<kind>actor|target)_(?P<step>\d+)\.pt")
SHAPE_KEYS = ("format", "obs_dim", "act_dim")


def chosen(folder: Path, kind: str, first: int, last: int | None) -> list[Path]:
    """The snapshots of `kind` ("both": either) with first <= step <= last, by name."""
    paths = []
    for path in sorted(folder.glob("*.pt")):
        match = SNAPSHOT.fullmatch(path.name)
        step = int(match["step"]) if match else -1
        in_range = first <= step and (last is None or step <= last)
        if match and kind in ("both", match["kind"]) and in_range:
            paths.append(path)
    return paths


def average(paths: list[Path]) -> dict:
    """The first file's policy state with the mean of every file's actor weights; the files
    must share their format, sizes and network shapes (ModelError otherwise)."""
    states = [load_tensors(path) for path in paths]
    first = states[0]

    def shape(state: dict) -> list:
        sizes = [state[key] for key in SHAPE_KEYS]
        return sizes + [(name, tuple(t.shape)) for name, t in state["actor"].items()]

    for path, state in zip(paths, states):
        if not all(key in state for key in (*SHAPE_KEYS, "actor")):
            raise ModelError(f"{path}: not a TD3 policy file")
        if shape(state) != shape(first):
            raise ModelError(f"{path}: its actor differs in shape from {paths[0]}'s")
    actor = {
        name: sum(state["actor"][name] for state in states) / len(states) for name in first["actor"]
    }
    return {**first, "actor": actor}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("snapshots", type=Path)
    parser.add_argument("--from-step", type=int, default=0)
    parser.add_argument("--to-step", type=int, default=None)
    parser.add_argument("--kind", choices=("target", "actor", "both"), default="target")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    paths = chosen(args.snapshots, args.kind, args.from_step, args.to_step)
    if not paths:
        print(f"error: no {args.kind} snapshots in range in {args.snapshots}", file=sys.stderr)
        return 2
    try:
        save_policy(average(paths), args.out)  # with its .npz
    except ModelError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    names = ", ".join(path.name for path in paths)
    print(f"{args.out}: the mean of {len(paths)} actors ({names})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
