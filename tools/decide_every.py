"""Read or set how often a TD3 model file's deployed act decides (`decide_every`): every
k-th 50 Hz step, whatever action_repeat it learned with, for td3_policy, `evaluate`, `load_act`
and an ONNX export alike. Set it only where selection episodes chose it (docs/models.md);
0 goes back to deciding as trained. The file is rewritten atomically. Not a test.

Usage: python tools/decide_every.py MODEL [K]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

from walker_ros.errors import ModelError
from walker_ros.learning.common.checkpoints import load_tensors, save_policy
from walker_ros.learning.td3.td3 import TD3


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="a TD3 model file (td3_policy's)")
    parser.add_argument("every", type=int, nargs="?", help="steps between decisions; 0: trained")
    args = parser.parse_args(argv)
    try:
        config = TD3.load_policy(args.model).config
        if args.every is not None:
            if args.every < 0:
                raise ModelError(f"decide_every must be 0 or more, got {args.every}")
            state = load_tensors(args.model)
            state["config"] = json.dumps(json.loads(state["config"]) | {"decide_every": args.every})
            save_policy(state, args.model)  # with its .npz
            config = dataclasses.replace(config, decide_every=args.every)
    except ModelError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(
        f"{args.model}: decides every {config.deployed_repeat} steps (learned with "
        f"action_repeat {config.action_repeat})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
