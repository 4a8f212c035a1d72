"""The branching DQN (walker_ros.learning.dqn): its heads, that it learns, its deployed act,
resume, the trainer's `algorithm:=dqn` and `dqn_policy`'s errors."""

from __future__ import annotations

import csv
import statistics

import numpy as np
import pytest
import torch
from tiny_runs import tiny_params

from walker_ros.deployment.models import model_path
from walker_ros.deployment.numpy_policies import GreedyPolicy, training_record
from walker_ros.deployment.policies import load_act
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate, evaluate_through_ros
from walker_ros.learning.common.checkpoints import save_tensors
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.dqn.dqn import DQN, BranchingQ, DQNConfig
from walker_ros.learning.dqn.training import train_dqn
from walker_ros.learning.evolution.evolution import Evolution, EvolutionConfig, EvolvedPolicy
from walker_ros.nodes.trainer import TrainerNode
from walker_ros.testing import next_domain_id

SMALL = DQNConfig(
    bins=11, hidden=(32, 32), batch_size=32, buffer_size=2_000, learning_starts=100, update_every=1
)


def test_each_joint_has_a_head_of_bins_around_its_state_value():
    net = BranchingQ(24, 4, DQNConfig(bins=7, hidden=(16, 16)))
    obs = torch.randn(5, 24)
    q = net(obs)
    assert q.shape == (5, 4, 7)
    value = net.value(net.trunk(obs))
    assert torch.allclose(q.mean(dim=-1), value, atol=1e-6)  # the advantages average zero


@pytest.mark.slow
def test_it_learns_each_joints_best_torque():
    """One-step episodes whose reward is highest at torques (0.6, -0.2, 1.0, -1.0)."""
    agent = DQN(24, 4, SMALL, seed=0)
    best = np.array([0.6, -0.2, 1.0, -1.0], dtype=np.float32)
    rng = np.random.default_rng(1)
    for _ in range(2_000):
        obs = rng.standard_normal(24).astype(np.float32)
        bins = rng.integers(0, SMALL.bins, 4)
        reward = -np.abs(agent.levels[bins] - best).sum()
        agent.add(obs, bins, reward, obs, True)
    for _ in range(1_500):
        agent.update()
    policy = GreedyPolicy(agent.policy_state())
    for obs in rng.standard_normal((5, 24)).astype(np.float32):
        assert np.allclose(policy(obs), best, atol=0.21)  # the bin nearest each, or the next


def test_the_deployed_act_takes_the_nets_greedy_bins():
    agent = DQN(24, 4, SMALL, seed=3)
    policy = GreedyPolicy(agent.policy_state())
    for obs in np.random.default_rng(0).standard_normal((20, 24)).astype(np.float32):
        greedy = agent.net(torch.as_tensor(obs[None])).argmax(dim=-1)[0].numpy()
        assert np.array_equal(policy.bin_indices(obs), greedy)
        assert np.array_equal(policy(obs), agent.levels[greedy])


@pytest.mark.slow
def test_a_stopped_run_resumes_its_steps_buffer_and_logs(tmp_path):
    asked = []

    def after_300_steps() -> bool:
        asked.append(1)
        return len(asked) > 300

    kwargs = dict(eval_interval=0, checkpoint_interval=10_000, log=lambda _: None)
    kwargs |= {"snapshot_interval": 250}
    first = train_dqn(EnvSpec(), SMALL, tmp_path, 600, should_stop=after_300_steps, **kwargs)
    stopped_at = first.size
    resumed = train_dqn(EnvSpec(), SMALL, tmp_path, 600, **kwargs)
    assert 0 < stopped_at < 600 and resumed.size == 600
    with (tmp_path / "episodes.csv").open() as f:
        episodes = [int(r["episode"]) for r in csv.DictReader(f)]
    assert episodes == list(range(len(episodes)))
    assert training_record(tmp_path / "final.pt")["step"] == 600
    snapshots = sorted(p.name for p in (tmp_path / "snapshots").iterdir())
    assert snapshots == [f"dqn_{n:07d}.{kind}" for n in (250, 500) for kind in ("npz", "pt")]
    obs = np.random.default_rng(0).normal(size=(50, 24)).astype(np.float32)
    for path in (tmp_path / "final.pt", tmp_path / "snapshots" / "dqn_0000500.pt"):
        from_pt, from_npz = load_act("dqn", path), load_act("dqn", path.with_suffix(".npz"))
        np.testing.assert_array_equal([from_npz(o) for o in obs], [from_pt(o) for o in obs])
        assert training_record(path.with_suffix(".npz")) == training_record(path)


def test_a_checkpoint_of_other_settings_is_one_error(tmp_path):
    kwargs = dict(eval_interval=0, log=lambda _: None)
    train_dqn(EnvSpec(), SMALL, tmp_path, 50, **kwargs)
    other = DQNConfig(**{**vars(SMALL), "bins": 5})
    with pytest.raises(ModelError, match="checkpoint's bins is 11"):
        train_dqn(EnvSpec(), other, tmp_path, 100, **kwargs)


@pytest.mark.parametrize("other", [("td3", "nominal"), ("qlearning", "nominal")])
def test_another_learners_model_is_one_error_line(other):
    with pytest.raises(ModelError) as err:
        load_act("dqn", model_path(*other))
    assert str(model_path(*other)) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow
def test_the_shipped_model_walks():
    """dqn.pt: the snapshot chosen on 100 selection episodes, 1% of them falls (docs/models.md).
    12 of them here: which ones fall depends on the CPU's last bits, how many does not (more
    than 3 falls has odds under 1 in 1,000 at a fall rate of 3%)."""
    result = evaluate(load_act("dqn"), 12, seed=2_000_000)
    assert result.outcomes.count("fell") <= 3 and statistics.median(result.returns) > 300


def test_the_trainer_learns_and_writes_a_loadable_model(ros, tmp_path):
    published = []
    trainer = ros.add(TrainerNode, parameter_overrides=tiny_params("dqn", tmp_path / "dqn"))
    trainer.publish_progress = published.append
    model = trainer.train(lambda: False)
    assert model == tmp_path / "dqn" / "model.pt"
    assert load_act("dqn", model)(np.zeros(24, dtype=np.float32)).shape == (4,)
    assert published and all("return" in row for row in published)


def untrained_models(tmp_path) -> dict:
    dqn = DQN(24, 4, SMALL, seed=5)
    save_tensors(dqn.policy_state(), tmp_path / "dqn.pt")
    evolution = Evolution(EvolutionConfig())
    EvolvedPolicy(evolution.net, evolution.shipped).save(tmp_path / "ga.npz")
    return {"dqn": tmp_path / "dqn.pt", "ga": tmp_path / "ga.npz"}


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["dqn", "ga"])
def test_through_ros_each_new_learner_gives_the_in_process_returns(tmp_path, monkeypatch, policy):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    model = untrained_models(tmp_path)[policy]
    local = evaluate(load_act(policy, model), 2, seed=8)
    through_ros = evaluate_through_ros(load_act(policy, model), 2, seed=8)
    assert through_ros.returns == local.returns
    assert through_ros.outcomes == local.outcomes
