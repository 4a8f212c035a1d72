"""The shipped parameter files (config/) start the nodes they name, through `--params-file`
as `ros2 run` and launch pass them."""

import dataclasses
import json
from pathlib import Path

import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter

from walker_ros.contract import ACT_DIM, OBS_DIM
from walker_ros.deployment.models import torch_model_path
from walker_ros.learning.td3.td3 import TD3
from walker_ros.nodes.recorder import RecorderNode
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.trainer import TrainerNode
from walker_ros.testing import next_domain_id

CONFIG = Path(__file__).resolve().parents[1] / "config"


@pytest.fixture
def params_context(request):
    """A context initialised with `--ros-args --params-file <config/NAME>`."""
    context = rclpy.Context()
    args = ["walker-ros", "--ros-args", "--params-file", str(CONFIG / request.param)]
    rclpy.init(args=args, context=context, domain_id=next_domain_id())
    nodes = []
    yield context, nodes
    for node in nodes:
        node.destroy_node()
    context.try_shutdown()


def file_parameters(name: str, node: str) -> dict:
    return yaml.safe_load((CONFIG / name).read_text())[node]["ros__parameters"]


def assert_parameters(node, expected: dict, prefix: str = "") -> None:
    """Each of the file's values, nested ones by their dotted names (perturb.noise.lidar)."""
    for key, value in expected.items():
        if isinstance(value, dict):
            assert_parameters(node, value, f"{prefix}{key}.")
        else:
            assert node.get_parameter(prefix + key).value == value, prefix + key


@pytest.mark.parametrize("params_context", ["walk.yaml"], indirect=True)
def test_walk_yaml_starts_the_sim_and_the_recorder(params_context, tmp_path):
    context, nodes = params_context
    for namespace in ("/", "/w1"):  # walk.launch.py's namespace:=/w1 too
        sim = SimNode(context=context, namespace=namespace)
        nodes.append(sim)
        assert_parameters(sim, file_parameters("walk.yaml", "/**/sim"))
        assert sim.mode == "realtime" and sim.markers_every == 5
        output = Parameter("output", value=str(tmp_path / namespace.strip("/") / "bag"))
        recorder = RecorderNode(context=context, namespace=namespace, parameter_overrides=[output])
        nodes.append(recorder)
        assert_parameters(recorder, file_parameters("walk.yaml", "/**/recorder"))


@pytest.mark.parametrize("params_context", ["train_ros.yaml"], indirect=True)
def test_train_ros_yaml_starts_namespaced_sims_and_the_trainer(params_context):
    context, nodes = params_context
    for namespace in ("/w1", "/w2"):
        sim = SimNode(context=context, namespace=namespace)
        nodes.append(sim)
        assert_parameters(sim, file_parameters("train_ros.yaml", "/**/sim"))
        assert sim.mode == "lockstep" and not sim.publish_clock
    trainer = TrainerNode(context=context)
    nodes.append(trainer)
    assert_parameters(trainer, file_parameters("train_ros.yaml", "trainer"))
    assert trainer.namespaces == ["/w1", "/w2"]


@pytest.mark.parametrize("params_context", ["train_robust_td3.yaml"], indirect=True)
def test_the_robust_recipe_file_starts_the_trainer_as_the_shipped_model_trained(params_context):
    context, nodes = params_context
    trainer = TrainerNode(context=context)
    nodes.append(trainer)
    record = json.loads((CONFIG.parent / "docs/td3_robust_late_run/config.json").read_text())
    assert trainer.hidden == record["td3"]["hidden"]
    assert trainer.batch_size == record["td3"]["batch_size"]
    assert trainer.curriculum_steps == record["train"]["curriculum_steps"]
    spans = {name: str(span) for name, span in trainer.conditions.spans.items()}
    assert spans == record["train"]["conditions"]
    shipped = TD3.load_policy(torch_model_path("td3", "robust"))
    assert shipped.obs_dim == OBS_DIM + ACT_DIM * trainer.command_history
    assert [shipped.actor.fc1.out_features, shipped.actor.fc2.out_features] == trainer.hidden


@pytest.mark.parametrize("params_context", ["train_hardcore_td3.yaml"], indirect=True)
def test_the_hardcore_recipe_file_starts_the_trainer_as_its_recorded_run(params_context):
    context, nodes = params_context
    trainer = TrainerNode(context=context)
    nodes.append(trainer)
    record = json.loads((CONFIG.parent / "docs/td3_hardcore_run/config.json").read_text())
    train, td3 = record["train"], record["td3"]
    assert trainer.hardcore is train["hardcore"] is True
    assert (trainer.hidden, trainer.batch_size) == (td3["hidden"], td3["batch_size"])
    assert (trainer.actor_lr, trainer.critic_warmup) == (td3["actor_lr"], td3["critic_warmup"])
    assert trainer.fall_reward == train["fall_reward"]
    assert (trainer.total_steps, trainer.seed) == (train["total_steps"], train["seed"])
    intervals = ("checkpoint_interval", "snapshot_interval", "eval_interval", "eval_episodes")
    assert all(getattr(trainer, name) == train[name] for name in intervals)
    assert torch_model_path("td3", trainer.init_policy).name == Path(train["init_policy"]).name
    shipped = TD3.load_policy(torch_model_path("td3", trainer.init_policy))
    assert shipped.obs_dim == OBS_DIM + ACT_DIM * trainer.command_history


def recorded(run: str, learner: str) -> dict:
    return json.loads((CONFIG.parent / "docs" / run / "config.json").read_text())[learner]


@pytest.mark.parametrize("params_context", ["train_dqn.yaml"], indirect=True)
def test_the_dqn_recipe_file_starts_the_trainer_as_its_recorded_run(params_context):
    context, nodes = params_context
    trainer = TrainerNode(context=context)
    nodes.append(trainer)
    record = recorded("dqn_run", "dqn")
    assert trainer.algorithm == "dqn"
    assert {k: trainer.dqn[k] for k in trainer.dqn} == {k: record[k] for k in trainer.dqn}
    assert (trainer.buffer_size, trainer.learning_starts) == (
        record["buffer_size"], record["learning_starts"]
    )  # fmt: skip
    assert trainer.fall_reward == record["fall_reward"]


@pytest.mark.parametrize(
    "params_context, run", [("train_ga.yaml", "ga_run"), ("train_ga_es.yaml", "ga_es_run")],
    indirect=["params_context"],
)  # fmt: skip
def test_each_ga_stage_file_starts_the_trainer_as_its_recorded_run(
    params_context, run, tmp_path, monkeypatch
):
    """All but the generations (the files stop where the recorded runs were stopped by hand)
    and the ES stage's starting file (a copy of the first stage's best.npz); a setting added
    since a run was recorded is at its default, which keeps the recorded behaviour (off)."""
    from walker_ros.learning.evolution.evolution import Evolution, EvolutionConfig, EvolvedPolicy

    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs/ga").mkdir(parents=True)
    start = Evolution(EvolutionConfig())
    EvolvedPolicy(start.net, start.shipped).save(tmp_path / "runs/ga/best.npz")
    context, nodes = params_context
    trainer = TrainerNode(context=context)
    nodes.append(trainer)
    config = json.loads(json.dumps(dataclasses.asdict(trainer.evolution)))  # tuples as lists
    record = recorded(run, "evolution")
    for key in ("generations", "init_policy"):
        config.pop(key), record.pop(key, None)
    defaults = dataclasses.asdict(EvolutionConfig())
    assert {key: config.pop(key) for key in set(config) - set(record)} == {
        "reevaluate": 0,  # off: the elite by the generation's own episodes, as recorded
        "reevaluate_episodes": defaults["reevaluate_episodes"],
    }
    assert config == record


@pytest.mark.parametrize(
    "params_context, name, run",
    [
        ("train_hardcore_fast.yaml", "train_hardcore_fast.yaml", "td3_hardcore_fast_run"),
        ("train_lstm.yaml", "train_lstm.yaml", "lstm_run"),
        ("train_late_td3.yaml", "train_late_td3.yaml", "td3_late_run"),
    ],
    indirect=["params_context"],
)
def test_the_lever_recipe_files_start_the_trainer_as_the_shipped_models_run(
    params_context, name, run
):
    context, nodes = params_context
    trainer = TrainerNode(context=context)
    nodes.append(trainer)
    assert_parameters(trainer, file_parameters(name, "trainer"))
    train, td3 = recorded(run, "train"), recorded(run, "td3")
    assert (trainer.hardcore, trainer.reward_scale) == (train["hardcore"], train["reward_scale"])
    assert (trainer.total_steps, trainer.seed) == (train["total_steps"], train["seed"])
    assert (trainer.action_repeat, trainer.buffer_size) == (
        td3["action_repeat"],
        td3["buffer_size"],
    )
    assert (trainer.hidden, trainer.layer_norm) == (td3["hidden"], td3["layer_norm"])
    if trainer.algorithm == "lstm":
        assert (trainer.memory, trainer.lstm_units) == (td3["memory"], td3["lstm_units"])
    else:
        assert td3["memory"] == 0
    spans = {name: str(span) for name, span in trainer.conditions.spans.items()}
    assert (spans, trainer.curriculum_steps) == (train["conditions"], train["curriculum_steps"])
