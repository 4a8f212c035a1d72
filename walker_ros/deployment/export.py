"""Write a policy's actor as ONNX (observation in, action in [-1, 1] out)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from walker_ros.deployment.models import model_path
from walker_ros.deployment.numpy_policies import MLP, load_deployed
from walker_ros.deployment.onnx_policy import INPUT_NAME, OUTPUT_NAME, REPEAT_KEY, OnnxActor
from walker_ros.errors import ModelError

OPSET, IR_VERSION = 17, 8  # what onnxruntime 1.14 and later read


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", choices=("td3",), required=True, help="learner to export")
    parser.add_argument("--model", help="model file (default: the one shipped in the package)")
    parser.add_argument("out", help="the ONNX file to write")


def export_td3(model: str | Path, out: str | Path) -> Path:
    """Write the actor of a walker_ros TD3 model file (`.npz`, or `.pt` with torch) as ONNX
    (`obs` -> `action`): its three layers as Gemm nodes on the file's float32 weights, the
    ReLUs and the tanh; its deployed repeat in the metadata."""
    from onnx import TensorProto, helper, numpy_helper, save

    deployed = load_deployed("td3", model)
    if deployed.kind != "td3":
        raise ModelError(f"{model}: a TD3 with memory has no ONNX form here: run lstm_policy")
    deployed.act()  # its sizes checked
    inputs = int(deployed.meta["input_dim"])
    nodes, weights, x = [], [], INPUT_NAME
    for i, name in enumerate(MLP):
        w, b = (deployed.weights[f"{name}.{part}"] for part in ("weight", "bias"))
        weights += [numpy_helper.from_array(w, f"{name}.weight")]
        weights += [numpy_helper.from_array(np.ascontiguousarray(b), f"{name}.bias")]
        y = f"{name}_linear"
        nodes.append(helper.make_node("Gemm", [x, f"{name}.weight", f"{name}.bias"], [y], transB=1))
        x = f"{name}_relu" if i < len(MLP) - 1 else OUTPUT_NAME
        nodes.append(helper.make_node("Relu" if x != OUTPUT_NAME else "Tanh", [y], [x]))
    graph = helper.make_graph(
        nodes,
        "walker_ros_td3_actor",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", inputs])],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, ["batch", 4])],
        weights,
    )
    onnx_model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    onnx_model.ir_version = IR_VERSION
    repeat = int(deployed.meta.get("repeat", 1))
    if repeat > 1:
        entry = onnx_model.metadata_props.add()
        entry.key, entry.value = REPEAT_KEY, str(repeat)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save(onnx_model, out)
    return out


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
