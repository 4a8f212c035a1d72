"""Write the deployed `.npz` beside torch policy files (default: every shipped `.pt` in
walker_ros/deployment/models), what a policy node runs with numpy alone. The trainer writes
one beside each policy file it saves; this is for files from before, or edited by hand. Not a
test.

Usage: python tools/export_deployed.py [MODEL.pt ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from walker_ros.deployment.models import MODELS_DIR
from walker_ros.deployment.numpy_policies import write_deployed
from walker_ros.deployment.torch_files import load_tensors
from walker_ros.errors import ModelError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="*", type=Path, help="torch policy files (.pt)")
    args = parser.parse_args(argv)
    try:
        for model in args.models or sorted(MODELS_DIR.glob("*.pt")):
            out = write_deployed(load_tensors(model), model)
            print(f"{model} -> {out} ({out.stat().st_size / 1e6:.2f} MB)")
    except ModelError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
