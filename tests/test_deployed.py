"""The deployed `.npz` files: each shipped one acts bit for bit as the `.pt` it came from, the
trainer writes one beside every policy file, another learner's file is one error line, and no
policy node imports torch."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from scripts import load_script

from walker_ros.deployment.models import SHIPPED, model_path, torch_model_path
from walker_ros.deployment.numpy_policies import GreedyPolicy, training_record
from walker_ros.deployment.policies import load_act
from walker_ros.errors import ModelError
from walker_ros.executables import EXECUTABLES
from walker_ros.learning.common.checkpoints import load_tensors
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.td3.td3 import TD3, TD3Config, deployed
from walker_ros.learning.td3.training import TrainConfig, train_td3
from walker_ros.testing import next_domain_id

TORCH_SHIPPED = [(p, name) for p in ("td3", "lstm", "dqn") for name in SHIPPED[p]]


def acts_of(act, observations: np.ndarray) -> np.ndarray:
    """The actions of one episode's observations in order (the acts keep state)."""
    return np.array([act(obs) for obs in observations])


def torch_file_act(policy: str, pt):
    """The act as it was built from a `.pt` before the `.npz` files: from the learner."""
    if policy == "dqn":
        return GreedyPolicy(load_tensors(pt))
    return deployed(TD3.load_policy(pt))


@pytest.mark.parametrize(("policy", "name"), TORCH_SHIPPED)
def test_a_shipped_npz_acts_bit_for_bit_as_its_pt(policy, name):
    npz, pt = model_path(policy, name), torch_model_path(policy, name)
    assert (npz.suffix, pt.suffix, npz.stem) == (".npz", ".pt", pt.stem)
    observations = np.random.default_rng(0).normal(size=(300, 24)).astype(np.float32)
    expected = acts_of(torch_file_act(policy, pt), observations)
    np.testing.assert_array_equal(acts_of(load_act(policy, name), observations), expected)
    np.testing.assert_array_equal(acts_of(load_act(policy, pt), observations), expected)
    assert training_record(npz) == training_record(pt)


def test_the_trainer_writes_a_loadable_npz_equal_to_its_pt(tmp_path):
    cfg = TrainConfig(
        total_steps=300,
        out_dir=str(tmp_path),
        eval_interval=0,
        snapshot_interval=300,
        collect_in_worker=False,
    )
    agent_cfg = TD3Config(hidden=(16, 16), learning_starts=200, action_repeat=2)
    train_td3(EnvSpec(action_repeat=2), cfg, agent_cfg, log=lambda line: None)
    observations = np.random.default_rng(1).normal(size=(50, 24)).astype(np.float32)
    for pt in [tmp_path / "final.pt", *sorted((tmp_path / "snapshots").glob("*.pt"))]:
        npz = pt.with_suffix(".npz")
        assert npz.is_file(), f"no {npz.name} beside {pt.name}"
        act = load_act("td3", npz)
        assert act.repeat == 2
        expected = acts_of(deployed(TD3.load_policy(pt)), observations)
        np.testing.assert_array_equal(acts_of(act, observations), expected)
        assert training_record(npz) == training_record(pt)


def test_the_export_tool_writes_the_npz_of_a_pt(tmp_path):
    main = load_script("tools/export_deployed.py").main
    pt = tmp_path / "model.pt"
    pt.write_bytes(torch_model_path("td3", "late").read_bytes())
    assert main([str(pt)]) == 0
    observations = np.random.default_rng(2).normal(size=(40, 24)).astype(np.float32)
    np.testing.assert_array_equal(
        acts_of(load_act("td3", tmp_path / "model.npz"), observations),
        acts_of(load_act("td3", "late"), observations),
    )
    assert main([str(tmp_path / "none.pt")]) == 2


@pytest.mark.parametrize(
    ("policy", "other", "message"),
    [
        ("ga", ("td3", "robust"), "not a walker_ros evolved (ga) policy"),
        ("td3", ("ga", "nominal"), "not a walker_ros deployed (td3, lstm, dqn) policy"),
        ("td3", ("qlearning", "nominal"), "not a walker_ros deployed (td3, lstm, dqn) policy"),
        ("qlearning", ("dqn", "nominal"), "not a walker_ros.tabular.qlearning/1 model"),
        ("dqn", ("td3", "nominal"), "not a walker_ros DQN policy"),
        ("td3", ("dqn", "nominal"), "not a walker_ros TD3 model"),
        ("td3", ("lstm", "nominal"), "a TD3 with memory: run it with lstm_policy"),
        ("lstm", ("td3", "robust"), "a TD3 without memory: run it with td3_policy"),
    ],
)
def test_another_learners_npz_is_one_error_line(policy, other, message):
    path = model_path(*other)
    with pytest.raises(ModelError) as err:
        load_act(policy, path)
    text = str(err.value)
    assert message in text and str(path) in text and "\n" not in text


def test_a_mismatched_or_corrupt_npz_is_one_error_line(tmp_path):
    with np.load(model_path("td3", "nominal"), allow_pickle=False) as data:
        arrays = {name: data[name] for name in data.files}
    meta = json.loads(str(arrays["meta"]))
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays | {"meta": np.array(json.dumps(meta | {"hidden": [400, 64]}))})
    with pytest.raises(ModelError, match=r"fc2.weight is \[300, 400\], its sizes say \[64, 400\]"):
        load_act("td3", bad)
    np.savez(bad, **arrays | {"fc1.weight": arrays["fc1.weight"].astype(np.float64)})
    with pytest.raises(ModelError, match="float32"):
        load_act("td3", bad)
    for content in (b"", b"not a model file", b"PK\x03\x04garbage"):
        bad.write_bytes(content)
        with pytest.raises(ModelError, match="cannot read model file") as err:
            load_act("td3", bad)
        assert "\n" not in str(err.value)


POLICIES = sorted(name.removesuffix("_policy") for name in EXECUTABLES if name.endswith("_policy"))


@pytest.mark.slow
def test_no_policy_node_imports_torch(tmp_path):
    """Each policy executable's node, made as its main makes it (default model), in a fresh
    interpreter; and an exported ONNX file run by td3_policy."""
    from walker_ros.deployment.export import export_td3

    onnx = export_td3(model_path("td3", "nominal"), tmp_path / "td3.onnx")
    script = textwrap.dedent(
        f"""
        import importlib
        import sys
        import numpy as np
        import rclpy
        from rclpy.parameter import Parameter
        from walker_ros.executables import EXECUTABLES

        rclpy.init()
        runs = [(p, None) for p in {POLICIES!r}] + [("td3", {str(onnx)!r})]
        for policy, model in runs:
            module = importlib.import_module(EXECUTABLES[policy + "_policy"].split(":")[0])
            overrides = [Parameter("model", value=model)] if model else []
            node = module.policy_node(make_act=module.policy_act(policy), name=policy + "_policy",
                                      parameter_overrides=overrides)
            node.act(np.zeros(24, dtype=np.float32))
            node.destroy_node()
            assert "torch" not in sys.modules, (policy, model)
        print("no torch:", len(runs))
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "ROS_DOMAIN_ID": str(next_domain_id())},
    )
    assert done.returncode == 0, done.stderr
    assert f"no torch: {len(POLICIES) + 1}" in done.stdout
