"""ONNX: the exported TD3 acts as the torch actor does, through ROS too; a Stable-Baselines3
model exported as its documentation shows runs on the sim; a model that breaks the contract
is one error line."""

from __future__ import annotations

import re

import numpy as np
import pytest
import torch
from recipes import run_recipe
from torch import nn

from walker_ros import cli
from walker_ros.deployment.models import torch_model_path
from walker_ros.deployment.onnx_policy import OnnxActor, load_onnx
from walker_ros.deployment.policies import load_act
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.learning.common.checkpoints import save_tensors
from walker_ros.learning.td3.td3 import TD3, TD3Config
from walker_ros.robot.action_repeat import RepeatAct
from walker_ros.robot.command_history import HistoryAct
from walker_ros.ros_env import RosWalkerEnv


@pytest.mark.slow
def test_exported_td3_acts_as_the_torch_actor_and_runs_through_ros_as_in_process(tmp_path, ros):
    out = tmp_path / "td3.onnx"
    assert cli.main(["export", "--policy", "td3", "--model", "nominal", str(out)]) == 0
    actor = OnnxActor(out)
    assert (actor.input_name, actor.output_name, actor.input_dim) == ("obs", "action", 24)
    seen = []
    onnx_act = load_act("onnx", str(out))

    def recording(obs: np.ndarray) -> np.ndarray:
        seen.append(obs)
        return onnx_act(obs)

    through_ros = ros.run_episodes(recording, 2, ros.add_sim(seed=5), timeout=120)
    torch_actor = TD3.load_policy(torch_model_path("td3", "nominal")).actor.eval()
    with torch.no_grad():
        expected = torch_actor(torch.as_tensor(np.array(seen))).numpy()
    np.testing.assert_allclose(np.array([onnx_act(o) for o in seen]), expected, atol=1e-5)
    # The same ONNX actor in the in-process env: the very same returns. (The torch actor's
    # actions, equal to 1e-5, send a chaotic 1,600-step walk on a path of its own.)
    assert evaluate(onnx_act, 2, seed=5).returns == through_ros.returns


def test_a_model_with_a_command_history_takes_the_longer_input(tmp_path):
    agent = TD3(24 + 2 * 4, 4, TD3Config(hidden=(16, 16), buffer_size=1))
    model = tmp_path / "history.pt"
    save_tensors(agent.policy_state(), model)
    out = tmp_path / "history.onnx"
    assert cli.main(["export", "--policy", "td3", "--model", str(model), str(out)]) == 0
    assert OnnxActor(out).input_dim == 32
    onnx_act, numpy_act = load_act("td3", str(out)), load_act("td3", str(model))
    assert isinstance(onnx_act, HistoryAct) and onnx_act.history.length == 2
    rng = np.random.default_rng(0)
    for obs in rng.normal(size=(20, 24)).astype(np.float32):
        np.testing.assert_allclose(onnx_act(obs), numpy_act(obs), atol=1e-5)


@pytest.mark.parametrize(("decide_every", "deployed"), [(0, 3), (2, 2)])
def test_an_exported_action_repeat_decides_as_the_torch_file_does(tmp_path, decide_every, deployed):
    config = TD3Config(hidden=(16, 16), buffer_size=1, action_repeat=3, decide_every=decide_every)
    model = tmp_path / "repeat.pt"
    save_tensors(TD3(24 + 4, 4, config).policy_state(), model)
    out = tmp_path / "repeat.onnx"
    assert cli.main(["export", "--policy", "td3", "--model", str(model), str(out)]) == 0
    assert OnnxActor(out).action_repeat == deployed
    onnx_act, numpy_act = load_act("onnx", str(out)), load_act("td3", str(model))
    assert isinstance(onnx_act, RepeatAct) and onnx_act.repeat == numpy_act.repeat == deployed
    rng = np.random.default_rng(0)
    for obs in rng.normal(size=(20, 24)).astype(np.float32):
        np.testing.assert_allclose(onnx_act(obs), numpy_act(obs), atol=1e-5)


def export(module: nn.Module, inputs: int, path) -> None:
    torch.onnx.export(module.eval(), (torch.zeros(1, inputs),), str(path), input_names=["x"])


@pytest.mark.parametrize(
    "module, inputs, message",
    [
        (nn.Linear(25, 4), 25, "input 'x': an input of 25 values is not 24 + k * 4"),
        (nn.Linear(24, 3), 24, "must be float32 [batch, 4], gives tensor(float) of shape (3,)"),
    ],
)
def test_a_mismatched_model_is_one_error_line(tmp_path, capsys, module, inputs, message):
    path = tmp_path / "bad.onnx"
    export(module, inputs, path)
    with pytest.raises(ModelError, match=re.escape(message)):
        load_onnx(path)
    capsys.readouterr()  # what the export printed
    code = cli.main(["evaluate", "--policy", "onnx", "--model", str(path), "--episodes", "1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.startswith("error: ") and message in err and "\n" not in err


@pytest.mark.parametrize("content", [None, b"not a protobuf"])
def test_a_missing_or_unreadable_file_is_a_model_error(tmp_path, content):
    path = tmp_path / "model.onnx"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ModelError, match=re.escape(str(path))):
        load_onnx(path)
    with pytest.raises(ModelError, match="needs a model file"):
        load_act("onnx", "")


@pytest.mark.slow
def test_stable_baselines3_trained_on_ros_env_runs_on_the_sim(tmp_path, ros):
    from stable_baselines3 import TD3 as SB3TD3

    ros.add_sim("/train")
    env = RosWalkerEnv("/train", context=ros.context, executor=ros.executor)
    model = SB3TD3(
        "MlpPolicy",
        env,
        learning_starts=100,
        batch_size=32,
        seed=0,
        policy_kwargs={"net_arch": [32, 32]},
        device="cpu",
    )
    model.learn(total_timesteps=300)
    env.close()
    path = tmp_path / "sb3_td3.onnx"
    run_recipe("sb3")["export_sb3"](model, str(path))  # as docs/models-from-...md shows
    act = load_act("onnx", str(path))
    observations = np.random.default_rng(0).uniform(-1, 1, (16, 24)).astype(np.float32)
    for obs in observations:
        expected, _ = model.predict(obs, deterministic=True)
        np.testing.assert_allclose(act(obs), expected, atol=1e-5)
    result = ros.run_episodes(act, 1, ros.add_sim("/eval", seed=2), timeout=120)
    assert result.returns == evaluate(act, 1, seed=2).returns
