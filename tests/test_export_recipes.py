"""The export recipes of docs/models-from-other-libraries.md, run as written there: SB3's TD3,
SAC and PPO and a CleanRL actor, exported to ONNX under the pinned torch, run by the policy
loader and every policy executable, each equal to its library's own action."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from recipes import run_recipe

from walker_ros.deployment.policies import load_act
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.robot.walker_env import make_env


def observations(n: int = 64) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, (n, 24)).astype(np.float32)


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ["TD3", "SAC", "PPO"])
def test_a_stable_baselines3_model_exports_and_acts_as_predict(tmp_path, algorithm):
    import stable_baselines3

    algo = getattr(stable_baselines3, algorithm)
    small = {"policy_kwargs": {"net_arch": [32, 32]}, "seed": 0, "device": "cpu"}
    if algorithm == "PPO":
        trained = algo("MlpPolicy", make_env(), n_steps=64, batch_size=32, n_epochs=1, **small)
    else:
        trained = algo("MlpPolicy", make_env(), learning_starts=32, batch_size=32, **small)
    trained.learn(total_timesteps=64)
    path = tmp_path / "walker.onnx"
    run_recipe("sb3")["export_sb3"](algo.load(_saved(trained, tmp_path), device="cpu"), str(path))
    act = load_act("onnx", str(path))
    for obs in observations():
        expected, _ = trained.predict(obs, deterministic=True)
        np.testing.assert_allclose(act(obs), np.clip(expected, -1, 1), atol=1e-5)
    assert evaluate(load_act("td3", str(path)), 1, seed=3).returns  # any learner's node runs it


def _saved(model, folder: Path) -> Path:
    """The model as the user has it: a saved zip."""
    model.save(folder / "walker.zip")
    return folder / "walker.zip"


@pytest.mark.slow
def test_a_cleanrl_actor_exports_and_acts_as_itself(tmp_path):
    scope = run_recipe("cleanrl")
    actor = scope["Actor"](make_env())
    scope["export_cleanrl"](actor, str(tmp_path / "actor.onnx"))
    act = load_act("onnx", str(tmp_path / "actor.onnx"))
    with torch.no_grad():
        expected = actor(torch.from_numpy(observations())).numpy()
    for obs, action in zip(observations(), expected):
        np.testing.assert_allclose(act(obs), action, atol=1e-5)
