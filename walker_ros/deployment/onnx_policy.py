"""Policies as ONNX files: run any actor with onnxruntime (export.py writes TD3's). No ROS.

The contract: one float32 input of shape [batch, 24 + 4k] (the observation, then the last k
commands, newest first: `command_history`) and a float32 output of shape [batch, 4], the
action (taken as it is, clipped to [-1, 1]). Input and output names are free (`walker-ros
export` writes `obs` and `action`; Stable-Baselines3's recipe writes `input`); a model with
several outputs (an SB3 PPO policy: actions, values, log-probabilities) is read from its
first. The batch dimension may be dynamic or 1. An actor that decides every k-th step says so
in the model's metadata (`action_repeat`: k; absent: every step). Loading runs no code from the
file: ONNX is a protobuf graph, nothing is unpickled.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from walker_ros.contract import ACT_DIM, Act
from walker_ros.errors import ModelError
from walker_ros.robot.action_repeat import deployed_act
from walker_ros.robot.command_history import CommandHistory

INPUT_NAME, OUTPUT_NAME = "obs", "action"
REPEAT_KEY = "action_repeat"


class OnnxActor:
    """`actor(x) -> action` for one input row, with onnxruntime on one CPU thread."""

    def __init__(self, path: str | Path):
        import onnxruntime as ort

        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: model file not found")
        options = ort.SessionOptions()
        options.intra_op_num_threads = options.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(
                str(path), options, providers=["CPUExecutionProvider"]
            )
        except Exception as err:  # onnxruntime raises its own untyped errors for bad files
            raise ModelError(f"{path}: not a readable ONNX model: {err}") from None
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1:
            raise ModelError(f"{path}: ONNX actor needs one input, has {len(inputs)}")
        self.input_name = inputs[0].name
        shape = inputs[0].shape
        if inputs[0].type != "tensor(float)" or len(shape) != 2 or not isinstance(shape[1], int):
            raise ModelError(
                f"{path}: input {self.input_name!r} must be float32 [batch, 24 + 4k], "
                f"is {inputs[0].type} {shape}"
            )
        self.input_dim = shape[1]
        try:
            self.history_length = CommandHistory.length_for(self.input_dim)
        except ValueError as err:
            raise ModelError(f"{path}: input {self.input_name!r}: {err}") from None
        self.output_name = outputs[0].name
        repeat = self.session.get_modelmeta().custom_metadata_map.get(REPEAT_KEY, "1")
        if not repeat.isdigit() or int(repeat) < 1:
            raise ModelError(f"{path}: metadata {REPEAT_KEY} must be a positive integer: {repeat}")
        self.action_repeat = int(repeat)
        action = self(np.zeros(self.input_dim, dtype=np.float32))
        if action.shape != (ACT_DIM,) or outputs[0].type != "tensor(float)":
            raise ModelError(
                f"{path}: output {self.output_name!r} must be float32 [batch, {ACT_DIM}], "
                f"gives {outputs[0].type} of shape {action.shape} for one observation"
            )

    def __call__(self, x: np.ndarray) -> np.ndarray:
        batch = np.asarray(x, dtype=np.float32).reshape(1, -1)
        out = self.session.run([self.output_name], {self.input_name: batch})[0]
        return np.asarray(out).reshape(-1)


def load_onnx(path: str | Path) -> Act:
    """The act of an ONNX actor (with its command history when its input is longer);
    raises ModelError for a missing or unreadable file or one that breaks the contract."""
    actor = OnnxActor(path)

    def act(x: np.ndarray) -> np.ndarray:
        return np.clip(actor(x), -1.0, 1.0)

    return deployed_act(act, actor.history_length, actor.action_repeat)
