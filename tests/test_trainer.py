"""The trainer node: local and ROS experience, CSV logs, checkpoints, resume, progress."""

import csv
import json
import threading

import numpy as np
import pytest
import torch
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter

from walker_ros import contract
from walker_ros.deployment.models import torch_model_path
from walker_ros.learning.common.checkpoints import load_tensors, training_record
from walker_ros.learning.tabular.tabular import MonteCarlo, QLearning
from walker_ros.learning.tabular.training import train_tabular
from walker_ros.learning.td3.td3 import TD3, ReplayBuffer, TD3Config
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import StartupError
from walker_ros.nodes.trainer import TrainerNode, train_until_done
from walker_ros.robot.walker_env import EnvUnavailable


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


def tiny_td3(out, **extra):
    values = dict(
        algorithm="td3",
        output=str(out),
        total_steps=300,
        learning_starts=100,
        checkpoint_interval=100,
        eval_interval=150,
        eval_episodes=1,
        batch_size=16,
    )
    return params(**{**values, **extra})


def rows(path):
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_local_td3_logs_checkpoints_and_resumes(ros, tmp_path, capfd):
    out = tmp_path / "run"
    trainer = ros.add(TrainerNode, parameter_overrides=tiny_td3(out))
    progress = []
    ros.add(Node, "watcher").create_subscription(
        DiagnosticArray, contract.TRAINER_PROGRESS, progress.append, contract.STEP_QOS
    )
    model = trainer.train(lambda: False)
    assert TD3.load_policy(model).predict(make_obs()).shape == (4,)
    said = f"model written to {model}; policy nodes run {model.with_suffix('.npz')}"
    assert said in capfd.readouterr().err
    first = rows(out / "episodes.csv")
    assert first and int(first[-1]["step"]) <= 300
    assert [r["step"] for r in rows(out / "evals.csv")] == ["150", "300"]
    assert (out / "checkpoint.pt").exists()
    ros.spin_until(lambda: len(progress) >= len(first), timeout=5)
    assert len(progress) == len(first)

    again = ros.add(TrainerNode, parameter_overrides=tiny_td3(out, total_steps=450))
    again.train(lambda: False)
    state = load_tensors(out / "checkpoint.pt")
    assert int(state["step"]) == 450  # 150 more steps, not 450 from scratch
    assert int(state["episode"]) >= len(first)
    assert [r["step"] for r in rows(out / "evals.csv")] == ["150", "300", "450"]

    # critics that learned with a layer norm resume with it or not at all, and nothing is lost
    other = ros.add(TrainerNode, parameter_overrides=tiny_td3(out, layer_norm=False))
    with pytest.raises(StartupError, match=r"checkpoint\.pt: .* resume with layer_norm:=true"):
        other.train(lambda: False)
    assert int(load_tensors(out / "checkpoint.pt")["step"]) == 450

    # a resumed run may change its buffer's capacity: it keeps the newest transitions it held
    resized = tiny_td3(out, total_steps=500, buffer_size=200)
    smaller = ros.add(TrainerNode, parameter_overrides=resized)
    smaller.train(lambda: False)
    state = load_tensors(out / "checkpoint.pt")
    assert len(state["agent"]["buffer"]["obs"]) == 200 and int(state["step"]) == 500
    assert json.loads((out / "config.json").read_text())["td3"]["buffer_size"] == 200


@pytest.mark.slow
def test_snapshots_keep_the_actor_and_its_average_at_each_interval(ros, tmp_path):
    out = tmp_path / "run"
    trainer = ros.add(TrainerNode, parameter_overrides=tiny_td3(out, snapshot_interval=100))
    trainer.train(lambda: False)
    names = sorted(p.name for p in (out / "snapshots").glob("*.pt"))
    steps = ("0000100", "0000200", "0000300")
    assert names == [f"actor_{s}.pt" for s in steps] + [f"target_{s}.pt" for s in steps]
    deployed = sorted(p.name for p in (out / "snapshots").glob("*.npz"))
    assert deployed == [name.replace(".pt", ".npz") for name in names]  # each one's .npz
    kept = {name: load_tensors(out / "snapshots" / name)["actor"] for name in names}

    def same(a, b):
        return all(torch.equal(kept[a][k], kept[b][k]) for k in kept[a])

    assert not same("actor_0000100.pt", "actor_0000300.pt")  # each one the actor of its time
    assert not same("actor_0000300.pt", "target_0000300.pt")  # the average lags (tau 0.005)
    for name in names:
        assert TD3.load_policy(out / "snapshots" / name).predict(make_obs()).shape == (4,)
    record = training_record(out / "snapshots/target_0000200.pt")  # its budget goes with it
    assert record["decisions"] == record["env_steps"] == 200 and record["wall_s"] > 0


@pytest.mark.slow
def test_stop_request_checkpoints_and_returns(ros, tmp_path):
    out = tmp_path / "run"
    trainer = ros.add(TrainerNode, parameter_overrides=tiny_td3(out, total_steps=100_000))
    calls = []
    trainer.train(lambda: calls.append(1) or len(calls) > 50)
    assert (out / "checkpoint.pt").exists()
    assert not (out / "final.pt").exists()


@pytest.mark.parametrize("asked, code", [(False, 1), (True, 0)], ids=["sim-died", "stopping"])
def test_a_lost_sim_is_exit_1_unless_a_stop_was_asked(ros, tmp_path, monkeypatch, asked, code):
    trainer = ros.add(TrainerNode, parameter_overrides=tiny_td3(tmp_path / "run"))

    def sim_leaves(stopped):
        raise EnvUnavailable("the sim left")

    monkeypatch.setattr(trainer, "train", sim_leaves)
    assert train_until_done(trainer, lambda: asked) == code


@pytest.mark.slow
def test_ros_source_drives_several_sims_like_a_vector_env(ros, tmp_path):
    for ns in ("/w1", "/w2"):
        ros.add(SimNode, namespace=ns, parameter_overrides=params(mode="lockstep"))
    spinning = threading.Event()

    def spin():
        while not spinning.is_set():
            ros.executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        out = tmp_path / "run"
        trainer = TrainerNode(
            context=ros.context,
            parameter_overrides=tiny_td3(out, source="ros", namespaces=["/w1", "/w2"]),
        )
        trainer.train(lambda: False)
        trainer.destroy_node()
    finally:
        spinning.set()
        thread.join()
    assert rows(out / "episodes.csv")
    assert (out / "model.pt").exists()


def test_tabular_training_writes_a_loadable_table(ros, tmp_path):
    out = tmp_path / "q"
    trainer = ros.add(
        TrainerNode, parameter_overrides=params(algorithm="qlearning", episodes=3, output=str(out))
    )
    model = trainer.train(lambda: False)
    assert QLearning.load(model).act(make_obs()).shape == (4,)
    assert len(rows(out / "episodes.csv")) == 3


def test_tabular_node_stops_on_request_and_resumes(ros, tmp_path):
    out = tmp_path / "mc"
    overrides = params(algorithm="mc", episodes=5, output=str(out))
    asked = []
    ros.add(TrainerNode, parameter_overrides=overrides).train(
        lambda: len(asked) > 2 or asked.append(1)
    )
    assert len(rows(out / "episodes.csv")) == 3  # asked before each episode: True at the 4th
    assert (out / "checkpoint.npz").exists()
    ros.add(TrainerNode, parameter_overrides=overrides).train(lambda: False)
    assert [r["episode"] for r in rows(out / "episodes.csv")] == ["0", "1", "2", "3", "4"]


def test_a_corrupt_tabular_checkpoint_is_a_startup_error(ros, tmp_path):
    (tmp_path / "q").mkdir()
    (tmp_path / "q" / "checkpoint.npz").write_bytes(b"half a file")
    trainer = ros.add(
        TrainerNode, parameter_overrides=params(algorithm="qlearning", output=str(tmp_path / "q"))
    )
    with pytest.raises(StartupError, match="cannot read checkpoint file"):
        trainer.train(lambda: False)


@pytest.mark.parametrize("algorithm, cls", [("qlearning", QLearning), ("mc", MonteCarlo)])
def test_stopped_tabular_training_resumes_to_the_uninterrupted_table(tmp_path, algorithm, cls):
    from walker_ros.robot.walker_env import make_env

    whole = train_tabular(algorithm, make_env(), 6, 0, tmp_path / "whole")
    # One env for both parts: Box2D's world keeps state across resets, and no checkpoint can.
    env, out, done, messages = make_env(), tmp_path / "parts", [], []
    train_tabular(
        algorithm,
        env,
        6,
        0,
        out,
        done.append,
        checkpoint_interval=2,
        should_stop=lambda: len(done) == 3,
        log=messages.append,
    )
    parts = train_tabular(algorithm, env, 6, 0, out, done.append, log=messages.append)
    expected = rows(whole.parent / "episodes.csv")
    logged = rows(out / "episodes.csv")
    assert [r["episode"] for r in logged] == [str(i) for i in range(6)]  # each episode once
    assert [(r["step"], r["return"]) for r in logged] == [
        (r["step"], r["return"]) for r in expected
    ]
    assert messages == [
        f"resumed from {out / 'checkpoint.npz'} at step {expected[2]['step']}, episode 3"
    ]
    for name in cls.TABLES:
        assert np.array_equal(getattr(cls.load(parts), name), getattr(cls.load(whole), name))


def test_bad_parameters_are_startup_errors(ros):
    with pytest.raises(StartupError, match="algorithm"):
        ros.add(TrainerNode, parameter_overrides=params(algorithm="ppo"))
    with pytest.raises(StartupError, match="source"):
        ros.add(TrainerNode, parameter_overrides=params(source="cloud"))
    with pytest.raises(StartupError, match="set init_policy too"):
        ros.add(TrainerNode, parameter_overrides=params(anchor=0.4))
    with pytest.raises(
        StartupError, match="action_repeat, reward_scale and unfallen_replay are td3's"
    ):
        ros.add(TrainerNode, parameter_overrides=params(algorithm="dqn", action_repeat=3))
    with pytest.raises(StartupError, match="action_repeat"):
        ros.add(TrainerNode, parameter_overrides=params(action_repeat=0))
    with pytest.raises(StartupError, match="unfallen_replay"):
        ros.add(TrainerNode, parameter_overrides=params(algorithm="mc", unfallen_replay=0.2))
    with pytest.raises(StartupError, match="unfallen_replay"):
        ros.add(TrainerNode, parameter_overrides=params(unfallen_replay=1.5))


@pytest.mark.slow
def test_the_trained_model_keeps_the_action_repeat_it_learned_with(ros, tmp_path):
    out = tmp_path / "run"
    overrides = tiny_td3(
        out, total_steps=150, action_repeat=2, reward_scale=5.0, unfallen_replay=0.2
    )
    model = ros.add(TrainerNode, parameter_overrides=overrides).train(lambda: False)
    assert TD3.load_policy(model).config.action_repeat == 2
    train = json.loads((out / "config.json").read_text())["train"]
    assert (train["reward_scale"], train["unfallen_replay"]) == (5.0, 0.2)


def test_the_recipe_gives_the_defaults_and_parameters_override_them(ros):
    fast = ros.add(TrainerNode)  # the default recipe
    assert (fast.hidden, fast.layer_norm) == ([128, 128], True)
    assert fast.buffer_size == TD3Config().buffer_size
    classic = ros.add(TrainerNode, parameter_overrides=params(recipe="classic"))
    assert (classic.hidden, classic.batch_size, classic.layer_norm) == ([400, 300], 100, False)
    mine = ros.add(TrainerNode, parameter_overrides=params(recipe="classic", hidden=[64, 32]))
    assert mine.hidden == [64, 32]
    for bad in (dict(recipe="sac"), dict(precision="fp16"), dict(hidden=[64])):
        with pytest.raises(StartupError, match=next(iter(bad))):
            ros.add(TrainerNode, parameter_overrides=params(**bad))


@pytest.mark.slow
@pytest.mark.parametrize("parallel", [True, False])
def test_a_target_return_stops_the_run_once_a_check_confirms_it(ros, tmp_path, parallel):
    out = tmp_path / "run"
    overrides = tiny_td3(
        out, total_steps=100_000, target_return=-1000.0, target_episodes=2, parallel=parallel
    )
    ros.add(TrainerNode, parameter_overrides=overrides).train(lambda: False)
    solved = json.loads((out / "solved.json").read_text())
    assert solved["step"] == 150 and solved["episodes"] == 2  # the first evaluation passed
    assert solved["mean"] >= -1000.0
    assert (out / "model.pt").read_bytes() == (out / "solved.pt").read_bytes()
    assert (out / "model.npz").read_bytes() == (out / "solved.npz").read_bytes()
    assert int(load_tensors(out / "checkpoint.pt")["step"]) < 100_000


def make_obs():
    from walker_ros.robot.walker_env import make_env

    return make_env().reset(seed=0)[0]


def test_checkpoint_size_follows_the_buffer_not_its_capacity(tmp_path):
    from walker_ros.learning.common.checkpoints import save_tensors
    from walker_ros.learning.td3.td3 import TD3Config

    agent = TD3(24, 4, TD3Config(buffer_size=200_000))
    for _ in range(10):
        agent.buffer.add(np.zeros(24), np.zeros(4), 0.0, np.zeros(24), False)
    save_tensors(agent.training_state(), tmp_path / "c.pt")
    assert (tmp_path / "c.pt").stat().st_size < 5_000_000  # the full buffer would be ~43 MB


def write_dataset(path, steps=300, seed=0):
    """Transitions as `walker-ros bag export` writes them, from a random rollout."""
    from walker_ros.robot.walker_env import make_env

    env, rng = make_env(), np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    columns = {k: [] for k in ("obs", "action", "reward", "next_obs", "terminated", "truncated")}
    for _ in range(steps):
        action = rng.uniform(-1, 1, 4).astype(np.float32)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        for key, value in zip(columns, (obs, action, reward, next_obs, terminated, truncated)):
            columns[key].append(value)
        obs = env.reset()[0] if terminated or truncated else next_obs
    np.savez(path, **{k: np.array(v) for k, v in columns.items()})


def test_offline_training_from_a_recorded_dataset(ros, tmp_path):
    write_dataset(tmp_path / "data.npz")
    out = tmp_path / "offline"
    overrides = tiny_td3(out, total_steps=0, dataset=str(tmp_path / "data.npz"), offline_updates=40)
    trainer = ros.add(TrainerNode, parameter_overrides=overrides)
    trainer.train(lambda: False)
    state = load_tensors(out / "checkpoint.pt")["agent"]
    assert len(state["buffer"]["obs"]) == 300  # the dataset, and no env step
    assert int(state["updates"]) == 40
    assert (out / "final.pt").exists()


def test_a_bad_dataset_is_a_startup_error(ros, tmp_path):
    (tmp_path / "bad.npz").write_bytes(b"not an npz")
    trainer = ros.add(
        TrainerNode, parameter_overrides=tiny_td3(tmp_path / "o", dataset=str(tmp_path / "bad.npz"))
    )
    with pytest.raises(StartupError, match="not a walker_ros dataset"):
        trainer.train(lambda: False)


def test_a_run_can_start_from_the_shipped_robust_actor(ros, tmp_path):
    out = tmp_path / "run"
    overrides = tiny_td3(
        out,
        recipe="classic",
        command_history=2,
        total_steps=150,
        eval_interval=0,
        init_policy="robust",
        critic_warmup=1_000,
        anchor=0.4,
    )
    ros.add(TrainerNode, parameter_overrides=overrides).train(lambda: False)
    shipped = TD3.load_policy(torch_model_path("td3", "robust")).actor.state_dict()
    final = load_tensors(out / "final.pt")
    assert all(torch.equal(final["actor"][name], shipped[name]) for name in shipped)
    assert json.loads(final["config"])["anchor"] == 0.4
    missing = tiny_td3(tmp_path / "o", init_policy=str(tmp_path / "none.pt"))
    with pytest.raises(StartupError, match="model file not found"):
        ros.add(TrainerNode, parameter_overrides=missing).train(lambda: False)


def test_n_step_targets_reach_the_learner(ros, tmp_path, monkeypatch):
    sampled = []
    original = ReplayBuffer.sample_n_step

    def sample_n_step(buffer, batch_size, n, gamma):
        sampled.append(n)
        return original(buffer, batch_size, n, gamma)

    monkeypatch.setattr(ReplayBuffer, "sample_n_step", sample_n_step)
    out = tmp_path / "run"
    overrides = tiny_td3(out, n_step=3, eval_interval=0, total_steps=200, parallel=False)
    ros.add(TrainerNode, parameter_overrides=overrides).train(lambda: False)
    assert json.loads(load_tensors(out / "final.pt")["config"])["n_step"] == 3
    assert sampled == [3] * 100  # one n-step batch per update past learning_starts


@pytest.mark.parametrize("shipped", ["nominal", "robust"])
def test_the_numpy_actor_acts_as_the_torch_one(shipped):
    from walker_ros.learning.td3.td3 import numpy_actor

    agent = TD3.load_policy(torch_model_path("td3", shipped))
    fast = numpy_actor(agent.actor)
    rng = np.random.default_rng(0)
    for obs in rng.normal(size=(100, agent.obs_dim)).astype(np.float32):
        np.testing.assert_allclose(fast(obs), agent.predict(obs), atol=1e-4)
