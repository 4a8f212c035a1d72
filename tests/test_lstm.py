"""TD3 with memory (`algorithm:=lstm`, `lstm_policy`): the window the deployed act reads is the
one training saw, its numpy LSTM is the torch one, and a trained file acts the same in
process and through ROS; resumes, wrong files and bad parameters."""

import numpy as np
import pytest
import torch
from rclpy.parameter import Parameter

from walker_ros.deployment.models import model_path
from walker_ros.deployment.policies import load_act
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate, evaluate_through_ros
from walker_ros.learning.common.checkpoints import load_tensors
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.td3.td3 import TD3, TD3Config
from walker_ros.learning.td3.td3 import numpy_actor as deployed_actor
from walker_ros.learning.td3.training import TrainConfig, train_td3
from walker_ros.nodes.spin import StartupError
from walker_ros.nodes.trainer import TrainerNode
from walker_ros.robot.action_repeat import RepeatAct
from walker_ros.robot.memory import MemoryAct, MemoryObservation
from walker_ros.robot.walker_env import make_env
from walker_ros.testing import next_domain_id

TINY = TD3Config(hidden=(16, 16), batch_size=16, learning_starts=100, lstm_units=8)


def train(out, spec, total_steps=300, agent=TINY):
    cfg = TrainConfig(
        total_steps=total_steps, out_dir=str(out), eval_interval=0, collect_in_worker=False
    )
    return train_td3(spec, cfg, agent, lambda _: None)


def test_the_numpy_actor_is_the_torch_actor():
    agent = TD3(24 + 6 * 28, 4, TD3Config(hidden=(32, 32), memory=6, buffer_size=1))
    inputs = torch.randn(20, agent.obs_dim)
    with torch.no_grad():
        expected = agent.actor(inputs).numpy()
    numpy_actor = deployed_actor(agent.actor)
    got = np.array([numpy_actor(x) for x in inputs.numpy()])
    np.testing.assert_allclose(got, expected, atol=1e-5)


def test_the_deployed_act_reads_the_window_training_saw():
    seen_in_training, seen_deployed = [], []

    def actor(record):
        def act(x):
            record.append(x.copy())
            return np.tanh(x[:4] + x[-4:])  # the newest command in the window feeds back

        return act

    env = MemoryObservation(make_env(), 3)
    raw = make_env()
    deployed = MemoryAct(actor(seen_deployed), 3, 24)
    train_actor, actions = actor(seen_in_training), []
    for episode in range(2):  # the window empties at each episode's start
        x, _ = env.reset(seed=episode)
        obs, _ = raw.reset(seed=episode)
        deployed.reset()
        for _ in range(10):
            action = train_actor(x)
            actions.append(action)
            np.testing.assert_array_equal(deployed(obs), action)
            x = env.step(action)[0]
            obs = raw.step(action)[0]
    np.testing.assert_array_equal(np.array(seen_deployed), np.array(seen_in_training))
    first = seen_in_training[10]  # an episode's first input: its observation, then zeros
    assert first.shape == (24 + 3 * 28,) and not first[24:].any() and first[:24].any()
    newest = seen_in_training[2][-28:]  # step 2 remembers step 1: what it saw and sent
    np.testing.assert_array_equal(newest[:24], seen_in_training[1][:24])
    np.testing.assert_allclose(newest[24:], actions[1], rtol=1e-6)


@pytest.fixture(scope="module")
def lstm_model(tmp_path_factory):
    """A tiny TD3 with a window of 4 decisions of 2 steps each."""
    out = tmp_path_factory.mktemp("lstm")
    agent = train(out, EnvSpec(memory=4, action_repeat=2))
    assert (agent.config.memory, agent.config.action_repeat) == (4, 2)
    return out


@pytest.mark.slow
def test_the_trained_file_acts_the_same_in_process_and_through_ros(lstm_model, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    model = lstm_model / "final.pt"
    act = load_act("lstm", model)
    assert isinstance(act, RepeatAct) and isinstance(act.act, MemoryAct)
    local = evaluate(act, 2, seed=6)
    through_ros = evaluate_through_ros(load_act("lstm", model), 2, seed=6)
    assert through_ros.returns == local.returns
    assert through_ros.outcomes == local.outcomes and through_ros.steps == local.steps


def test_a_file_of_the_other_td3_is_one_error(lstm_model):
    with pytest.raises(ModelError, match="a TD3 with memory: run it with lstm_policy"):
        load_act("td3", lstm_model / "final.pt")
    with pytest.raises(ModelError, match="a TD3 without memory: run it with td3_policy"):
        load_act("lstm", model_path("td3", "nominal"))


@pytest.mark.slow
def test_a_run_resumes_with_its_window_and_refuses_another(lstm_model, tmp_path):
    train(tmp_path, EnvSpec(memory=4), total_steps=150)
    resumed = train(tmp_path, EnvSpec(memory=4), total_steps=250)
    assert resumed.buffer.size == 250 and resumed.obs_dim == 24 + 4 * 28
    with pytest.raises(ModelError, match="a memory of 4 steps, this run's is 0"):
        train(tmp_path, EnvSpec(), total_steps=300)
    assert int(load_tensors(tmp_path / "checkpoint.pt")["step"]) == 250


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


def test_the_trainer_learns_with_memory_and_refuses_a_command_history(ros, tmp_path):
    with pytest.raises(StartupError, match="command_history:=0"):
        ros.add(TrainerNode, parameter_overrides=params(algorithm="lstm", command_history=2))
    values = dict(
        algorithm="lstm",
        output=str(tmp_path),
        total_steps=150,
        learning_starts=100,
        eval_interval=0,
        batch_size=16,
        hidden=[16, 16],
    )
    values |= {"lstm.memory": 3, "lstm.units": 8}
    model = ros.add(TrainerNode, parameter_overrides=params(**values)).train(lambda: False)
    config = TD3.load_policy(model).config
    assert (config.memory, config.lstm_units) == (3, 8)
