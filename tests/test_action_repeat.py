"""Action repeat and reward scale, the hardcore levers: a decision holds its command for k
steps in training and in deployment alike, and the trained file needs no parameter to run
so, in process or through ROS."""

import numpy as np
import pytest
from scripts import load_script

from walker_ros.deployment.policies import load_act
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate, evaluate_through_ros, sensed
from walker_ros.learning.common.checkpoints import load_tensors, training_record
from walker_ros.learning.common.collection import Collector, EnvSpec, Exploration
from walker_ros.learning.td3.td3 import TD3, TD3Config, numpy_actor
from walker_ros.learning.td3.training import TrainConfig, train_td3
from walker_ros.robot.action_repeat import ActionRepeat, RepeatAct, repeat_of
from walker_ros.robot.perturbations import Conditions, PerturbedWalker
from walker_ros.robot.walker_env import make_env
from walker_ros.testing import next_domain_id

TINY = TD3Config(hidden=(16, 16), batch_size=16, learning_starts=100)


def leaning(obs):
    """Deterministic and driven by the observation: falls within a few dozen steps."""
    return np.clip(np.array([obs[0], -obs[4], obs[1], obs[9]]) * 8.0, -1.0, 1.0)


def train(out, spec, total_steps=300, **extra):
    cfg = TrainConfig(
        total_steps=total_steps,
        out_dir=str(out),
        eval_interval=0,
        collect_in_worker=False,
        **extra,
    )
    return train_td3(spec, cfg, TINY, lambda _: None)


def test_a_step_is_k_env_steps_with_their_rewards_summed():
    plain, repeated = make_env(), ActionRepeat(make_env(), 3)
    assert repeat_of(repeated) == 3 and repeat_of(plain) == 1
    plain.reset(seed=4)
    repeated.reset(seed=4)
    action = np.array([0.5, -0.3, 0.2, 0.1], dtype=np.float32)
    steps = [plain.step(action) for _ in range(3)]
    obs, reward, terminated, truncated, info = repeated.step(action)
    np.testing.assert_array_equal(obs, steps[-1][0])
    assert reward == pytest.approx(sum(step[1] for step in steps), abs=1e-9)
    assert info["env_steps"] == 3 and not (terminated or truncated)


def test_a_fall_inside_a_decision_ends_it_and_reads_as_a_fall():
    summed = []  # each episode's last reward: -100 alone only where the fall came first
    for seed in range(6):
        env = ActionRepeat(make_env(), 4)
        obs, _ = env.reset(seed=seed)
        steps, done = 0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(leaning(obs))
            steps += info["env_steps"]
            done = terminated or truncated
        assert info["outcome"] == "fell"
        summed.append(reward)
        plain = make_env()
        obs, _ = plain.reset(seed=seed)
        n = 0
        while True:  # the same episode a step at a time, each command held for 4 steps
            if n % 4 == 0:
                held = leaning(obs)
            obs, _, terminated, truncated, _ = plain.step(held)
            n += 1
            if terminated or truncated:
                break
        assert n == steps
    assert any(r != -100.0 for r in summed)  # the outcome did not come from the reward


def test_the_deployed_act_decides_every_kth_observation_and_restarts_each_episode():
    calls = []

    class Inner:
        resets = 0

        def __call__(self, obs):
            calls.append(obs[0])
            return np.full(4, obs[0], dtype=np.float32)

        def reset(self):
            Inner.resets += 1

    act = RepeatAct(Inner(), 3)
    sent = [act(np.full(24, float(t)))[0] for t in range(7)]
    assert sent == [0, 0, 0, 3, 3, 3, 6] and calls == [0, 3, 6]
    act.reset()
    assert act(np.full(24, 9.0))[0] == 9 and Inner.resets == 1


def decisions(repeat: int, steps) -> list[int]:
    """The physics steps a RepeatAct decides at when it sees the observations of `steps`."""
    decided = []

    def inner(obs):
        decided.append(int(obs[0]))
        return np.zeros(4, dtype=np.float32)

    act = RepeatAct(inner, repeat)
    for step in steps:
        act.at(step)
        act(np.full(24, float(step)))
    return decided


@pytest.mark.parametrize(
    ("repeat", "period", "expected"),
    [
        (3, 1, [0, 3, 6]),  # at 50 Hz: every 3rd step, as trained
        (3, 2, [0, 2, 4, 6, 8, 10, 12]),  # 25 Hz: 40 ms is as near 60 ms as 80 ms is
        (4, 2, [0, 4, 8, 12]),  # 25 Hz: every 80 ms, as trained
        (4, 3, [0, 3, 6, 9, 12, 15, 18]),  # 16.7 Hz: 60 ms, not 120 ms
        (4, 4, [0, 4, 8, 12, 16, 20, 24]),  # 12.5 Hz: every observation, as trained
    ],
)
def test_the_deployed_act_decides_every_k_physics_steps_at_any_control_rate(
    repeat, period, expected
):
    assert decisions(repeat, range(0, 7 * period, period)) == expected


def test_the_deployed_act_decides_when_its_clock_goes_back():
    assert decisions(3, [100, 101, 5, 6]) == [100, 5]  # a sim restarted at step 5


@pytest.fixture(scope="module")
def repeat_model(tmp_path_factory):
    """A tiny TD3 trained with action_repeat 3 (its actor acts from step 100 on)."""
    out = tmp_path_factory.mktemp("repeat")
    agent = train(out, EnvSpec(action_repeat=3))
    assert agent.config.action_repeat == 3
    return out / "final.pt"


@pytest.mark.slow
def test_the_trained_file_decides_as_it_was_trained(repeat_model):
    agent = TD3.load_policy(repeat_model)
    act = load_act("td3", repeat_model)
    assert isinstance(act, RepeatAct) and act.repeat == 3
    # The oracle: decide on every third step's observation as sensed, hold it for three.
    actor, sim = numpy_actor(agent.actor), PerturbedWalker()
    returns, lengths, step = [], [], sim.reset(seed=5)
    for _ in range(2):  # evaluate's rule: reset(seed) once, then plain resets
        total = 0.0
        while not step.done:
            action = actor(sensed(step))
            for _ in range(3):
                step = sim.step(action)
                total += step.reward
                if step.done:
                    break
        returns.append(total)
        lengths.append(sim.episode_steps)
        step = sim.reset()
    deployed = evaluate(act, 2, seed=5)
    assert deployed.steps == lengths and deployed.returns == returns


def test_the_trained_file_gives_the_same_returns_through_ros(repeat_model, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    local = evaluate(load_act("td3", repeat_model), 2, seed=6)
    through_ros = evaluate_through_ros(load_act("td3", repeat_model), 2, seed=6)
    assert through_ros.returns == local.returns
    assert through_ros.outcomes == local.outcomes and through_ros.steps == local.steps


def test_the_trained_file_gives_the_same_returns_through_ros_at_25_hz(repeat_model, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    at_25_hz = Conditions.parse({"control_period": 2})
    local = evaluate(load_act("td3", repeat_model), 2, seed=6, conditions=at_25_hz)
    through_ros = evaluate_through_ros(
        load_act("td3", repeat_model), 2, seed=6, conditions=at_25_hz
    )
    assert through_ros.returns == local.returns
    assert through_ros.outcomes == local.outcomes and through_ros.steps == local.steps


def test_a_file_set_to_decide_more_often_does_so_everywhere(repeat_model, tmp_path, capsys):
    tool = load_script("tools/decide_every.py")
    model = tmp_path / "every2.pt"
    model.write_bytes(repeat_model.read_bytes())
    assert tool.main([str(model), "2"]) == 0
    assert "decides every 2 steps (learned with action_repeat 3)" in capsys.readouterr().out
    act = load_act("td3", model)
    assert isinstance(act, RepeatAct) and act.repeat == 2
    # As deciding at 25 Hz does: the same physics and observations, step for step.
    at_25_hz = evaluate(
        load_act("td3", repeat_model), 2, 6, conditions=Conditions.parse({"control_period": 2})
    )
    every_2 = evaluate(act, 2, seed=6)
    assert every_2.returns == pytest.approx(at_25_hz.returns) and every_2.steps == at_25_hz.steps
    assert tool.main([str(model), "0"]) == 0 and load_act("td3", model).repeat == 3
    assert tool.main([str(model), "-1"]) == 2 and tool.main([str(tmp_path / "none.pt")]) == 2
    assert "error: " in capsys.readouterr().err


def test_a_snapshot_records_env_steps_as_k_per_decision(tmp_path):
    train(tmp_path, EnvSpec(action_repeat=3), total_steps=200, snapshot_interval=100)
    record = training_record(tmp_path / "snapshots/actor_0000200.pt")
    assert record["decisions"] == 200 and record["env_steps"] == 600


def test_a_run_resumes_only_with_its_own_action_repeat(tmp_path):
    train(tmp_path, EnvSpec(action_repeat=2), total_steps=150)
    with pytest.raises(ModelError, match="action_repeat 2, this run's is 1: resume with"):
        train(tmp_path, EnvSpec(), total_steps=200)
    assert int(load_tensors(tmp_path / "checkpoint.pt")["step"]) == 150


def test_reward_scale_multiplies_what_the_buffer_learns_from(tmp_path):
    plain = train(tmp_path / "plain", EnvSpec(), total_steps=100, fall_reward=-5.0)
    scaled = train(
        tmp_path / "scaled", EnvSpec(), total_steps=100, fall_reward=-5.0, reward_scale=5.0
    )
    # The first 100 steps are uniform-random from the same seed: the same transitions.
    np.testing.assert_array_equal(plain.buffer.obs[:100], scaled.buffer.obs[:100])
    np.testing.assert_allclose(scaled.buffer.rewards[:100], 5.0 * plain.buffer.rewards[:100])


def test_a_time_limit_inside_a_decision_is_no_fall_and_bootstraps():
    env = ActionRepeat(make_env(max_episode_steps=30), 4)  # 7 decisions of 4 steps, one of 2
    collector = Collector([env], Exploration(4, random_steps=1_000), seed=0, step=0, episode=0)
    chunk = collector.collect(None, 16)
    ends = [i for i, outcome in enumerate(chunk.outcomes) if outcome]
    assert ends == [7, 15] and {chunk.outcomes[i] for i in ends} == {"time_limit"}
    assert not chunk.terminated.any()  # the buffer bootstraps from where the limit came
    assert [e["length"] for e in chunk.episodes] == [8, 8]
