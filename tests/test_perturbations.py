"""Each real-robot condition changes what it should and nothing else; nominal is Gymnasium."""

import json
import statistics

import numpy as np
import pytest

from walker_ros import cli, contract
from walker_ros.deployment.policies import load_act
from walker_ros.evaluation.evaluate import evaluate, evaluate_through_ros
from walker_ros.evaluation.robustness import SUITE
from walker_ros.robot.action_repeat import RepeatAct
from walker_ros.robot.command_history import CommandHistory, HistoryAct, HistoryObservation
from walker_ros.robot.perturbations import (
    CONDITIONS,
    Conditions,
    PerturbationError,
    PerturbedEnv,
    PerturbedWalker,
    Span,
    observation_noise,
)
from walker_ros.robot.walker_env import WalkerSim
from walker_ros.testing import next_domain_id


def actions(n, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, 4)).astype(np.float32)


def walker(seed=3, **values):
    w = PerturbedWalker(Conditions.parse(values))
    return w, w.reset(seed=seed)


def plain(seed=3):
    sim = WalkerSim()
    return sim, sim.reset(seed=seed)


def hull_x(sim):
    return sim.env.unwrapped.hull.position[0]


def test_nominal_is_exactly_gymnasium_and_draws_nothing():
    w, a = walker()
    sim, b = plain()
    rng_state = w.rng.bit_generator.state
    np.testing.assert_array_equal(a.obs, b.obs)
    for action in actions(400):
        x, y = w.step(action), sim.step(action)
        np.testing.assert_array_equal(x.obs, y.obs)
        assert (x.reward, x.state, x.done) == (y.reward, y.state, y.done)
        if x.done:
            break
    assert w.rng.bit_generator.state == rng_state


@pytest.mark.parametrize("delay", [1, 2])
def test_a_delay_of_n_shifts_the_applied_efforts_by_n_steps(delay):
    w, _ = walker(command_delay=delay)
    sim, _ = plain()
    sent = actions(300)
    applied = np.concatenate([np.zeros((delay, 4), np.float32), sent[:-delay]])
    for command, late in zip(sent, applied):
        x, y = w.step(command), sim.step(late)
        assert x.state == y.state and x.reward == y.reward
        assert np.array_equal(w.applied, late)  # what the sim reports applied
        if x.done:
            break
    assert w.episode_steps > 50


def test_noise_leaves_the_physics_untouched_and_has_its_std():
    noise = observation_noise(0.02)
    w, _ = walker(**noise)
    sim, _ = plain()
    errors = []
    for action in actions(200):
        x, y = w.step(action), sim.step(action)
        assert hull_x(w.sim) == hull_x(sim) and x.reward == y.reward  # the world is the same
        errors.append(np.subtract(x.state.joint_angles, y.state.joint_angles))
        if x.done:
            break
    errors = np.concatenate(errors)
    assert errors.std() == pytest.approx(noise["noise.joint_position"], rel=0.2)
    assert abs(errors.mean()) < 0.01


def test_noisy_lidar_keeps_misses_and_stays_in_range():
    w, _ = walker(**{"noise.lidar": 0.5})
    sim, _ = plain()
    for action in actions(100):
        x, y = w.step(action), sim.step(action)
        for noisy, true in zip(x.state.lidar_fractions, y.state.lidar_fractions):
            assert (noisy >= 1.0) == (true >= 1.0) and noisy >= 0.0
        if x.done:
            break


@pytest.mark.parametrize("strength", [0.5, 1.3])
def test_strength_scales_the_applied_torque(strength):
    w, _ = walker(motor_strength=strength)
    for action in actions(50):
        w.step(action)
        joints = w.env.unwrapped.joints
        expected = contract.MAX_EFFORT * strength * np.minimum(np.abs(action), 1.0)
        np.testing.assert_allclose([j.GetMaxMotorTorque() for j in joints], expected, rtol=1e-6)
        # joint_states reports what the motors really applied, within their scaled limit
        assert all(abs(t) <= e + 1e-3 for t, e in zip(w.step(action).state.joint_torques, expected))


def test_a_control_period_drives_k_physics_steps_and_adds_their_rewards():
    w, _ = walker(control_period=3)
    sim, _ = plain()
    commands = 0
    for action in actions(40) * 0.2:
        x = w.step(action)
        rewards = []
        for _ in range(3):
            rewards.append(sim.step(action).reward)
            if sim.env.unwrapped.game_over:
                break
        assert x.reward == pytest.approx(sum(rewards), abs=1e-12)
        assert hull_x(w.sim) == hull_x(sim)
        commands += 1
        if x.done:
            break
    assert 3 * (commands - 1) < w.episode_steps <= 3 * commands and commands > 10


def test_a_dropped_command_holds_the_last_one():
    w, _ = walker(command_drop=0.5)
    sim, _ = plain()
    held = np.zeros(4, np.float32)
    received = []
    for action in actions(200):
        received.append(w.receive(action))
        held = action if received[-1] else held
        x, y = w.physics_step(), sim.step(held)
        assert x.state == y.state
    assert 0.35 < np.mean(received) < 0.65


def test_late_commands_arrive_in_order_and_the_newest_is_applied():
    w, _ = walker(command_late=0.3, command_late_max=3)
    sim, _ = plain()
    sent = actions(300)
    applied = []  # per physics step: the index of the command applied (-1: none yet)
    for i, action in enumerate(sent):
        assert w.receive(action)  # late, never lost
        x = w.physics_step()
        assert x.state == sim.step(w.held).state  # the physics ran on the applied command
        matches = [j for j in range(i + 1) if np.array_equal(sent[j], w.held)]
        applied.append(matches[0] if matches else -1)
    lags = np.arange(len(sent)) - applied
    assert np.all(np.diff(applied) >= 0)  # in order: never an older command after a newer one
    assert lags.min() == 0 and lags.max() == 3  # at most command_late_max steps late
    held = np.mean(np.diff(applied) == 0)  # steps on which no new command arrived
    assert 0.2 < held < 0.55


def test_pushes_move_the_hull():
    w, _ = walker(push_impulse=8.0, push_interval=0.02)  # a push every step
    sim, _ = plain()
    action = np.zeros(4, np.float32)
    w.physics_step(), sim.step(action)
    dv = w.env.unwrapped.hull.linearVelocity[0] - sim.env.unwrapped.hull.linearVelocity[0]
    assert w.pushes == 1 and abs(dv) > 0.5


def test_effort_noise_changes_the_latched_command_only():
    w, _ = walker(effort_noise=8.0)
    w.receive(np.zeros(4, np.float32))
    w.physics_step()
    assert np.any(w.latched != 0) and np.all(w.held == 0)


def test_ranges_are_drawn_per_episode_from_the_seed():
    spec = {"motor_strength": "0.7..1.3", "command_delay": [0, 2], "push_impulse": 0.0}
    draws = []
    for _ in range(2):
        w, _ = walker(seed=11, **spec)
        draws.append([w.values] + [(w.reset(), w.values)[1] for _ in range(20)])
    assert draws[0] == draws[1]  # a function of the seed
    strengths = [d["motor_strength"] for d in draws[0]]
    assert min(strengths) >= 0.7 and max(strengths) <= 1.3 and len(set(strengths)) > 10
    assert {d["command_delay"] for d in draws[0]} == {0, 1, 2}
    assert w.in_force().keys() == {"motor_strength", "command_delay"} - (
        {"command_delay"} if w.values["command_delay"] == 0 else set()
    )


@pytest.mark.parametrize(
    "values, message",
    [
        ({"command_delay": -1}, ">= 0"),
        ({"noise.lidar": -0.1}, ">= 0"),
        ({"motor_strength": 0}, "> 0"),
        ({"motor_strength": "0.8..x"}, "cannot parse"),
        ({"motor_strength": "1.2..0.8"}, "low <= high"),
        ({"command_delay": 1.5}, "whole number"),
        ({"control_period": 0}, ">= 1"),
        ({"command_drop": 1.0}, "<= 0.99"),
        ({"command_late_max": 0}, ">= 1"),
        ({"no_such": 1}, "unknown condition"),
        ({"motor_strength": [1, 2, 3]}, "expected a number"),
    ],
)
def test_bad_values_are_refused(values, message):
    with pytest.raises(PerturbationError, match=message):
        Conditions.parse(values)


def test_every_condition_parses_from_a_range_string():
    for c in CONDITIONS:
        low = c.minimum + (1 if c.open_minimum or c.integer else 0)
        spec = Conditions.parse({c.name: f"{low}..{min(low + 1, c.maximum)}"})
        assert spec.spans[c.name].low == low


def test_the_training_env_is_the_walker():
    env = HistoryObservation(PerturbedEnv(Conditions.parse({"command_delay": 1})), 2)
    obs, _ = env.reset(seed=4)
    assert obs.shape == (32,) and env.observation_space.contains(obs)
    obs, *_ = env.step(np.ones(4))
    np.testing.assert_array_equal(obs[24:], [1, 1, 1, 1, 0, 0, 0, 0])


def test_history_act_feeds_back_its_own_commands():
    seen = []

    def actor(x):
        seen.append(x.copy())
        return np.full(4, len(seen) / 10, np.float32)

    act = HistoryAct(actor, 2)
    for _ in range(3):
        act(np.zeros(24, np.float32))
    np.testing.assert_allclose(seen[2][24:], [0.2] * 4 + [0.1] * 4)
    assert CommandHistory.length_for(32) == 2
    with pytest.raises(ValueError):
        CommandHistory.length_for(30)


def leaning(obs):
    return np.clip(np.array([obs[0], -obs[4], obs[1], obs[9]]) * 8.0, -1.0, 1.0)


@pytest.mark.slow
@pytest.mark.parametrize(
    "values",
    [
        observation_noise(0.02),
        {"command_delay": 2},
        {"motor_strength": "0.7..1.3"},
        {"control_period": 2},
        {"push_impulse": 6.0, "push_interval": 0.2},
        {"command_drop": 0.3},
        {"command_late": 0.3, "command_late_max": 2},
        {"effort_noise": 8.0},
    ],
    ids=["noise", "delay", "strength", "period", "pushes", "drop", "late", "effort_noise"],
)
def test_in_process_and_through_ros_agree_under_every_condition(monkeypatch, values):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    conditions = Conditions.parse(values)
    for make_act in (lambda: load_act("random", seed=5), lambda: leaning):
        local = evaluate(make_act(), 3, seed=9, conditions=conditions)
        through_ros = evaluate_through_ros(make_act(), 3, seed=9, conditions=conditions)
        assert through_ros.returns == local.returns
        assert through_ros.outcomes == local.outcomes
        assert through_ros.steps == local.steps


def test_evaluate_takes_conditions_on_the_command_line(capsys):
    args = ["evaluate", "--policy", "random", "--episodes", "2", "--json"]
    assert cli.main([*args, "--perturb", "motor_strength=0.5"]) == 0
    assert cli.main([*args, "--perturb", "motor_strength=0"]) == 2
    assert "motor_strength: must be > 0" in capsys.readouterr().err


def test_a_curriculum_widens_the_conditions_from_nominal():
    spec = Conditions.parse({"motor_strength": "0.7..1.3", "command_delay": [0, 2]})
    assert spec.scaled(0.0).spans["motor_strength"] == Span(1.0, 1.0)
    assert spec.scaled(0.5).spans["motor_strength"] == Span(0.85, 1.15)
    assert spec.scaled(0.5).spans["command_delay"] == Span(0, 1)
    assert spec.scaled(1.0) == spec
    env = PerturbedEnv(spec)
    env.set_difficulty(0.0)
    env.reset(seed=1)
    assert env.walker.in_force() == {}


@pytest.mark.slow
def test_robustness_suite_prints_a_row_per_level(capsys, tmp_path):
    plot = tmp_path / "robustness.png"
    argv = ["robustness", "--policy", "random", "--episodes", "1", "--jobs", "1"]
    assert cli.main([*argv, "--json", "--plot", str(plot)]) == 0
    rows = json.loads(capsys.readouterr().out)["policies"]["random"]
    assert [(r["condition"], r["level"]) for r in rows] == [(r.condition, r.level) for r in SUITE]
    assert all(r["episodes"] == 1 for r in rows)
    # random control ignores what it senses: noise changes nothing, a delay does
    assert rows[2]["returns"] == rows[0]["returns"] != rows[4]["returns"]
    assert plot.stat().st_size > 10_000


@pytest.mark.slow
def test_robustness_targets_run_on_a_local_ray_as_in_one_process(capsys, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    argv = ["robustness", "--policy", "random", "--episodes", "1", "--targets", "--json"]
    assert cli.main([*argv, "--jobs", "2"]) == 0
    two = json.loads(capsys.readouterr().out)["policies"]["random"]
    assert {r.pop("node") for r in two} == {"127.0.0.1"}  # Ray's node, kept on loopback
    assert cli.main([*argv, "--jobs", "1"]) == 0
    one = json.loads(capsys.readouterr().out)["policies"]["random"]
    assert [{k: v for k, v in r.items() if k != "node"} for r in one] == two
    assert {r["condition"] for r in two} == {r.condition for r in SUITE}
    assert all(r["middle"] or r["condition"] in ("nominal", "combined") for r in two)


def test_the_next_tier_runs_its_levels_beside_nominal_and_combined(capsys):
    argv = ["robustness", "--policy", "random", "--episodes", "1", "--jobs", "1", "--json"]
    assert cli.main([*argv, "--next-tier"]) == 0
    rows = json.loads(capsys.readouterr().out)["policies"]["random"]
    levels = [(r["condition"], r["level"]) for r in rows]
    assert levels == [
        ("nominal", "-"),
        ("sensor noise", "0.05"),
        ("command delay", "60 ms"),
        ("motor strength", "65%"),
        ("control rate", "12.5 Hz"),
        ("combined", "20 ms + noise 0.02 + 90%"),
    ]


@pytest.mark.slow
def test_robustness_markdown_has_a_column_per_policy(capsys):
    argv = ["robustness", "--policy", "random", "--policy", "mc", "--episodes", "1"]
    assert cli.main([*argv, "--targets", "--markdown", "--jobs", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0] == "| condition | level | random | mc |"
    assert len(lines) == 2 + len([r for r in SUITE if r.middle]) + 2  # + nominal, combined


def test_robustness_runs_the_rows_of_the_named_conditions(capsys, tmp_path):
    argv = ["robustness", "--policy", "random", "--episodes", "1", "--jobs", "1", "--json"]
    plot = tmp_path / "pushes.png"
    assert cli.main([*argv, "--condition", "pushes", "--plot", str(plot)]) == 0
    rows = json.loads(capsys.readouterr().out)["policies"]["random"]
    assert [r["level"] for r in rows] == [r.level for r in SUITE if r.condition == "pushes"]
    assert plot.stat().st_size > 5_000
    assert cli.main([*argv, "--condition", "gravity"]) == 2
    assert "unknown condition 'gravity'" in capsys.readouterr().err


def test_robustness_rows_run_on_the_hardcore_terrain_when_asked(capsys):
    argv = ["robustness", "--policy", "td3", "--model", "nominal", "--episodes", "2"]
    argv += ["--condition", "nominal", "--jobs", "1", "--json"]
    assert cli.main([*argv, "--hardcore"]) == 0
    result = json.loads(capsys.readouterr().out)
    (row,) = result["policies"]["td3 (nominal)"]
    assert result["hardcore"] is True
    hardcore = evaluate(load_act("td3", "nominal"), 2, seed=0, hardcore=True)
    assert row["returns"] == hardcore.returns != evaluate(load_act("td3", "nominal"), 2, 0).returns


def test_the_shipped_robust_model_reads_its_commands_and_agrees_through_ros(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    act = load_act("td3", "robust")
    assert isinstance(act, HistoryAct) and act.history.length == 2
    conditions = Conditions.parse({"command_delay": 1, "motor_strength": 0.8})
    local = evaluate(load_act("td3", "robust"), 1, seed=21, conditions=conditions)
    through_ros = evaluate_through_ros(load_act("td3", "robust"), 1, seed=21, conditions=conditions)
    assert through_ros.returns == local.returns and through_ros.steps == local.steps


@pytest.mark.slow
def test_the_shipped_robust_model_walks_a_late_weak_robot_where_the_nominal_falls():
    """20 ms late, motors at 80%: measured 0 of 30 falls for robust, 30 of 30 for nominal.
    Which episodes fall depends on the CPU's last bits; these counts have odds under 1 in 500
    of failing at fall rates of 5% and 90%."""
    conditions = Conditions.parse({"command_delay": 1, "motor_strength": 0.8})
    robust = evaluate(load_act("td3", "robust"), 10, seed=21, conditions=conditions)
    nominal = evaluate(load_act("td3", "nominal"), 10, seed=21, conditions=conditions)
    assert robust.outcomes.count("fell") <= 3 and statistics.median(robust.returns) > 280
    assert nominal.outcomes.count("fell") >= 6


def test_the_shipped_late_model_decides_a_late_slow_robot_as_in_process_through_ros(monkeypatch):
    """60 ms late at 12.5 Hz: it decides every second step (RepeatAct), so at every command
    the sim latches, and it reads its last command (HistoryAct)."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    act = load_act("td3", "late")
    assert isinstance(act, RepeatAct) and act.repeat == 2 and act.act.history.length == 1
    conditions = Conditions.parse({"command_delay": 3, "control_period": 4})
    local = evaluate(load_act("td3", "late"), 1, seed=21, conditions=conditions)
    through_ros = evaluate_through_ros(load_act("td3", "late"), 1, seed=21, conditions=conditions)
    assert through_ros.returns == local.returns and through_ros.steps == local.steps


@pytest.mark.slow
def test_the_shipped_late_model_walks_at_12_5_hz_where_the_robust_model_falls():
    """Commands every 80 ms: measured 0 of 20 falls for late, 12 of 20 for robust. These
    counts have odds under 1 in 500 of failing at fall rates of 2% and 60%."""
    conditions = Conditions.parse({"control_period": 4})
    late = evaluate(load_act("td3", "late"), 12, seed=21, conditions=conditions)
    robust = evaluate(load_act("td3", "robust"), 12, seed=21, conditions=conditions)
    assert late.outcomes.count("fell") <= 2 and statistics.median(late.returns) > 280
    assert robust.outcomes.count("fell") >= 2


def test_a_policy_node_takes_the_robust_model_by_name(ros):
    from rclpy.parameter import Parameter

    from walker_ros.nodes.policy import PolicyNode, policy_act

    node = ros.add(
        PolicyNode,
        "td3_policy",
        policy_act("td3"),
        parameter_overrides=[Parameter("model", value="robust")],
    )
    assert isinstance(node.act, HistoryAct)
