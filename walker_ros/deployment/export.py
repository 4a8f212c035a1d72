"""Write a policy's actor as ONNX (observation in, action in [-1, 1] out)."""

from __future__ import annotations

import argparse

from walker_ros.deployment.models import model_path
from walker_ros.deployment.onnx_policy import INPUT_NAME, OUTPUT_NAME, OnnxActor, export_td3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", choices=("td3",), required=True, help="learner to export")
    parser.add_argument("--model", help="model file (default: the one shipped in the package)")
    parser.add_argument("out", help="the ONNX file to write")


def main(args: argparse.Namespace) -> int:
    """Export, then load the file back with its contract checked, as the policies load it."""
    out = export_td3(model_path(args.policy, args.model), args.out)
    actor = OnnxActor(out)
    print(
        f"{out}: {INPUT_NAME} float32 [batch, {actor.input_dim}] -> "
        f"{OUTPUT_NAME} float32 [batch, 4]"
        + (f" (obs + last {actor.history_length} commands)" if actor.history_length else "")
    )
    return 0
