"""Parallel collection (a worker process steps the env while the learner updates) and the
precision choice: nothing lost or duplicated across a stop and resume, runs reproducible,
bf16 and fp32 learn the same."""

import csv
import dataclasses

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from walker_ros.deployment.policies import load_act
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.learning.common.checkpoints import load_tensors, save_tensors, training_record
from walker_ros.learning.common.collection import Collector, EnvSpec, Exploration
from walker_ros.learning.common.hardware import choose_precision
from walker_ros.learning.td3.td3 import TD3, TD3Config, numpy_actor
from walker_ros.learning.td3.training import TrainConfig, train_td3

TINY = TD3Config(hidden=(16, 16), batch_size=16, learning_starts=200)


def train(
    out, total_steps, should_stop=lambda: False, on_episode=None, spec=None, agent=TINY, **extra
):
    settings = dict(eval_interval=0, checkpoint_interval=10_000, sync_interval=50)
    cfg = TrainConfig(total_steps=total_steps, out_dir=str(out), **settings | extra)
    return train_td3(spec or EnvSpec(), cfg, agent, lambda _: None, on_episode, should_stop)


@pytest.mark.slow
def test_a_stopped_and_resumed_worker_run_holds_every_transition_once(tmp_path):
    ended = []  # stop once 5 episodes have ended, some way into the run
    train(tmp_path, 3_000, should_stop=lambda: len(ended) >= 5, on_episode=ended.append)
    stopped = load_tensors(tmp_path / "checkpoint.pt")
    stopped_at, episodes_then = int(stopped["step"]), int(stopped["episode"])
    # A stop lands between chunks of 50; one still being collected is dropped, never counted.
    assert 0 < stopped_at < 3_000 and stopped_at % 50 == 0
    assert not (tmp_path / "final.pt").exists()

    buffer = train(tmp_path, 3_000).buffer
    assert buffer.size == 3_000
    # Replay every stored action: each transition is the env's answer to the one before, in
    # order, with a new env where the resumed run built one (reset with seed + episode).
    for i in range(buffer.size):
        if i in (0, stopped_at):
            env = EnvSpec()()
            obs, _ = env.reset(seed=0 if i == 0 else episodes_then)
        np.testing.assert_array_equal(buffer.obs[i].numpy(), np.float32(obs))
        obs, reward, terminated, truncated, _ = env.step(buffer.actions[i].numpy())
        np.testing.assert_array_equal(buffer.next_obs[i].numpy(), np.float32(obs))
        assert buffer.rewards[i, 0].item() == np.float32(reward)
        assert buffer.terminated[i, 0].item() == float(terminated)
        if terminated or truncated:
            obs, _ = env.reset()


@pytest.mark.slow
def test_a_resumed_run_counts_its_wall_time_on_from_the_earlier_process(tmp_path):
    ended = []
    train(tmp_path, 1_000, should_stop=lambda: len(ended) >= 2, on_episode=ended.append)
    log, checkpoint = tmp_path / "episodes.csv", tmp_path / "checkpoint.pt"
    rows = list(csv.DictReader(log.open()))
    state = load_tensors(checkpoint)
    assert state["wall_s"] >= float(rows[-1]["wall_s"])  # the stop came after the last row
    save_tensors(state | {"wall_s": 3600.0}, checkpoint)  # as if it had trained for an hour
    train(tmp_path, 1_000, snapshot_interval=1_000)
    resumed = list(csv.DictReader(log.open()))[len(rows) :]
    assert resumed and all(float(r["wall_s"]) >= 3600.0 for r in resumed)
    assert training_record(tmp_path / "snapshots/actor_0001000.pt")["wall_s"] >= 3600.0


@pytest.mark.slow
def test_worker_runs_are_a_function_of_their_seed(tmp_path):
    first = train(tmp_path / "a", 800)
    second = train(tmp_path / "b", 800)
    assert torch.equal(first.buffer.actions[:800], second.buffer.actions[:800])
    for mine, theirs in zip(first.actor.parameters(), second.actor.parameters()):
        assert torch.equal(mine, theirs)
    assert first.updates == second.updates == 600  # one per transition past learning_starts


@pytest.mark.parametrize("collect_in_worker", [True, False])
def test_an_actor_that_reads_its_commands_trains_in_either_mode(tmp_path, collect_in_worker):
    spec = EnvSpec(command_history=2)
    agent = train(tmp_path, 400, spec=spec, collect_in_worker=collect_in_worker)
    assert agent.obs_dim == 24 + 2 * 4
    # Each stored observation ends with the two commands stored before it, newest first.
    actions = agent.buffer.actions[:400].numpy()
    for i in range(2, 60):
        np.testing.assert_array_equal(agent.buffer.obs[i, 24:28].numpy(), actions[i - 1])
        np.testing.assert_array_equal(agent.buffer.obs[i, 28:32].numpy(), actions[i - 2])


@pytest.mark.slow
def test_best_pt_is_the_actor_that_was_evaluated(tmp_path):
    # The evaluations run in their own process while the learner goes on updating.
    train(tmp_path, 1_200, eval_interval=200, eval_episodes=1)
    with open(tmp_path / "evals.csv", newline="") as f:
        evals = [float(row["mean"]) for row in csv.DictReader(f)]
    assert len(evals) == 6
    best = evaluate(load_act("td3", tmp_path / "best.pt"), 1, TrainConfig().eval_seed)
    assert round(best.summary()["mean"], 3) == max(evals)


@pytest.mark.slow
def test_a_run_starts_from_a_policy_file_and_its_critics_learn_it_first(tmp_path):
    train(tmp_path / "first", 300)
    start = tmp_path / "first" / "final.pt"
    initial = TD3.load_policy(start)
    quiet = dataclasses.replace(TINY, exploration_noise=0.0, critic_warmup=10**6)
    warming = train(tmp_path / "warming", 600, agent=quiet, init_policy=str(start))
    assert warming.updates == 400  # the critics learned...
    for net in (warming.actor, warming.actor_target):  # ...the actor waited for them
        for mine, theirs in zip(net.parameters(), initial.actor.parameters()):
            assert torch.equal(mine, theirs)
    # No random first steps: every action is the starting actor's (noise 0 here).
    act = numpy_actor(initial.actor)
    for obs, action in zip(warming.buffer.obs[:600].numpy(), warming.buffer.actions[:600].numpy()):
        np.testing.assert_array_equal(action, act(obs))

    learning = train(
        tmp_path / "learning",
        600,
        agent=dataclasses.replace(TINY, critic_warmup=100),
        init_policy=str(start),
    )
    assert not torch.equal(learning.actor.fc1.weight, initial.actor.fc1.weight)
    with pytest.raises(ModelError, match="hidden"):
        narrow = dataclasses.replace(TINY, hidden=(8, 8))
        train(tmp_path / "narrow", 300, agent=narrow, init_policy=str(start))


@pytest.mark.slow
def test_an_anchor_keeps_the_actor_near_its_start_across_a_resume(tmp_path):
    train(tmp_path / "first", 300)
    start = tmp_path / "first" / "final.pt"
    initial = TD3.load_policy(start).actor

    def drift(anchor: float) -> float:
        """Mean squared distance of the trained actor's actions from the starting actor's."""
        out, agent = tmp_path / f"anchor_{anchor}", dataclasses.replace(TINY, anchor=anchor)
        ended = []  # stopped after 3 episodes and resumed: the start actor is in the checkpoint
        train(
            out,
            1_500,
            should_stop=lambda: len(ended) >= 3,
            on_episode=ended.append,
            agent=agent,
            init_policy=str(start),
        )
        run = train(out, 1_500, agent=agent, init_policy=str(start))
        if anchor:
            for mine, theirs in zip(run.start_actor.parameters(), initial.parameters()):
                assert torch.equal(mine, theirs)
        with torch.no_grad():
            obs = run.buffer.obs[: run.buffer.size]
            return F.mse_loss(run.actor(obs), initial(obs)).item()

    free, anchored = drift(0.0), drift(2.0)
    print(f"drift: free {free:.4f}, anchored {anchored:.4f}")
    assert anchored < free / 4


def test_the_run_record_says_which_precision_it_chose(tmp_path):
    import json

    train(tmp_path, 300, precision="fp32")
    record = json.loads((tmp_path / "config.json").read_text())
    assert record["precision"] == "fp32" and record["td3"]["bf16"] is False
    assert record["cpu"]


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        ("fpu sse2 avx2 fma", "fp32"),  # Zen 1 to 3: bf16 only emulated
        ("avx2 avx512f avx512_bf16", "bf16"),  # Zen 4, Cooper Lake
        ("avx2 avx512f amx_bf16 amx_tile", "bf16"),  # Sapphire Rapids
    ],
)
def test_auto_precision_is_bf16_exactly_where_it_is_native(flags, expected):
    assert choose_precision("auto", flags) == expected
    assert choose_precision("fp32", flags) == "fp32"
    assert choose_precision("bf16", flags) == "bf16"


def test_an_unknown_precision_is_refused():
    with pytest.raises(ValueError, match="precision must be one of"):
        choose_precision("fp16")


def learn_a_bandit(bf16: bool) -> tuple[np.ndarray, np.ndarray]:
    """TD3 on one-step episodes whose best action is known (a* = tanh of a fixed linear map
    of the observation); returns the learned and the best actions on held-out observations."""
    rng = np.random.default_rng(0)
    weights = rng.normal(0.0, 1.0, (3, 2)).astype(np.float32)
    agent = TD3(3, 2, TD3Config(hidden=(32, 32), batch_size=64, bf16=bf16, buffer_size=5_000))
    for _ in range(5_000):
        obs = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
        action = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
        reward = -float(np.sum((action - np.tanh(obs @ weights)) ** 2))
        agent.buffer.add(obs, action, reward, obs, True)
    for _ in range(2_000):
        agent.update()
    test_obs = rng.uniform(-1.0, 1.0, (200, 3)).astype(np.float32)
    learned = np.stack([agent.predict(o) for o in test_obs])
    return learned, np.tanh(test_obs @ weights)


@pytest.mark.slow
def test_bf16_and_fp32_learn_the_same_on_a_small_problem():
    fp32, best = learn_a_bandit(bf16=False)
    bf16, _ = learn_a_bandit(bf16=True)
    assert np.abs(fp32 - best).mean() < 0.1
    assert np.abs(bf16 - best).mean() < 0.1
    assert np.abs(bf16 - fp32).mean() < 0.1


def test_a_curriculum_waits_its_start_then_widens():
    """curriculum_start steps at the curriculum's start, then widening over curriculum_steps."""

    env = EnvSpec(False, {"motor_strength": "0.5..1.5"})()
    levels = []
    env.unwrapped.set_difficulty = levels.append
    exploration = Exploration(4, random_steps=10**9, curriculum_steps=100, curriculum_start=50)
    collector = Collector([env], exploration, seed=0, step=0, episode=0)
    for _ in range(4):
        collector.collect(None, 50)
    env.close()
    # Set when the collector starts, then before each step: 0 to step 50, 1 from step 150.
    assert levels == [0.0] + [min(1.0, max(0, s - 50) / 100) for s in range(200)]
