"""The observation survives the trip through the messages, at every step of whole episodes."""

import math

import numpy as np
import pytest

from walker_ros import contract
from walker_ros.robot.walker_env import WalkerSim

JOINT_AND_CONTACT = [4, 5, 6, 7, 8, 9, 10, 11, 12, 13]


@pytest.mark.slow
@pytest.mark.parametrize("hardcore", [False, True])
def test_observation_round_trip_over_whole_episodes(hardcore):
    sim = WalkerSim(hardcore=hardcore)
    rng = np.random.default_rng(1)
    step, steps, episodes = sim.reset(seed=7), 0, 0
    contacts_seen = set()
    while episodes < 3:
        rebuilt = contract.to_observation(contract.to_messages(step.state, contract.stamp(steps)))
        # The shortcut evaluation and training take reads exactly what the messages say.
        np.testing.assert_array_equal(contract.state_observation(step.state), rebuilt)
        assert rebuilt.dtype == np.float32 and rebuilt.shape == (24,)
        np.testing.assert_array_equal(rebuilt[JOINT_AND_CONTACT], step.obs[JOINT_AND_CONTACT])
        np.testing.assert_allclose(rebuilt, step.obs, atol=1e-5, rtol=0)
        contacts_seen.update(rebuilt[[8, 13]].tolist())
        steps += 1
        if step.done:
            episodes += 1
            step = sim.reset()
        else:
            step = sim.step(rng.uniform(-1, 1, 4).astype(np.float32))
    assert contacts_seen == {0.0, 1.0}


def test_messages_use_ros_units_and_frames():
    sim = WalkerSim()
    state = sim.reset(seed=0).state
    msgs = contract.to_messages(state, contract.stamp(3))
    assert msgs.joint_states.name == list(contract.JOINT_NAMES)
    assert msgs.joint_states.effort[0] == pytest.approx(state.joint_torques[0])
    assert msgs.scan.range_max == pytest.approx(160 / 30)
    assert len(msgs.scan.ranges) == 10
    assert all(r == math.inf or 0 <= r <= msgs.scan.range_max for r in msgs.scan.ranges)
    for contact in msgs.contacts:
        assert contact.min_range == contact.max_range
        assert contact.range in (math.inf, -math.inf)
    # At rest the accelerometer reads +g along the hull's up axis (specific force).
    assert msgs.imu.linear_acceleration.z == pytest.approx(10.0 * math.cos(state.hull_angle))
    stamps = {contract.stamp_ns(m.header.stamp) for m in (msgs.joint_states, msgs.imu, msgs.scan)}
    assert stamps == {3 * 20_000_000}


def test_stamp_counts_physics_steps():
    assert contract.stamp_ns(contract.stamp(0)) == 0
    t = contract.stamp(51)
    assert (t.sec, t.nanosec) == (1, 20_000_000)


@pytest.mark.parametrize(
    "efforts",
    [[], [1.0, 2.0], [0.0] * 5, [math.nan, 0, 0, 0], [0, math.inf, 0, 0], [0, 0, -math.inf, 0]],
)
def test_bad_commands_are_errors(efforts):
    with pytest.raises(contract.CommandError):
        contract.effort_to_action(efforts)


def test_commands_scale_and_clip():
    action, clipped = contract.effort_to_action([40.0, -80.0, 0.0, 8.0])
    np.testing.assert_allclose(action, [0.5, -1.0, 0.0, 0.1], rtol=1e-6)
    assert not clipped
    action, clipped = contract.effort_to_action([200.0, 0, 0, -81])
    assert clipped and action[0] == 1.0 and action[3] == -1.0
    assert contract.action_to_effort(np.array([0.5, -1.0, 0.0, 1.0])) == [40.0, -80.0, 0.0, 80.0]


def test_episode_message_round_trip():
    summary = contract.EpisodeSummary(3, 42, 1600, -12.25, "time_limit")
    msg = contract.episode_message(summary, contract.stamp(10))
    assert contract.episode_summary(msg) == summary
    perturbed = contract.EpisodeSummary(
        4,
        42,
        800,
        3.5,
        "fell",
        {"command_delay": 1.0, "motor_strength": 0.8123456789},
        17,
        5,
        {1: 9, 2: 2, 5: 1, 10: 1},
        "hardcore",
        {"stump": 3, "pit": 2, "stairs": 1},
        "pit",
    )
    msg = contract.episode_message(perturbed, contract.stamp(3))
    assert contract.episode_summary(msg) == perturbed
    values = {kv.key: kv.value for kv in msg.status[0].values}
    assert values["late_runs"] == "1:9 2:2 5:1 10:1"  # lengths ascending, as documented
    assert perturbed.console_line() == (
        "episode 4: return 3.5 (fell at pit, 800 steps); no new command for 17 steps, "
        "5 in a row at most"
    )
    assert summary.console_line() == "episode 3: return -12.2 (time_limit, 1600 steps)"
    assert values["terrain"] == "hardcore" and values["obstacles"] == "pit:2 stairs:1 stump:3"
