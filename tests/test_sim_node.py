"""The sim node in-process: it equals a plain Gymnasium env and survives bad input."""

import resource

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from processes import Process
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from walker_ros import contract
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.sim import SimNode
from walker_ros.robot.walker_env import make_env


class Listener(Node):
    """Collects rewards, episode summaries, the clock and the applied efforts (by stamp)."""

    def __init__(self, **kwargs):
        super().__init__("listener", **kwargs)
        self.rewards, self.episodes, self.clock = [], [], []
        self.applied: dict[int, list[float]] = {}
        qos = contract.STEP_QOS
        self.create_subscription(JointState, contract.APPLIED, self.on_applied, qos)
        self.create_subscription(
            Float64, contract.REWARD, lambda m: self.rewards.append(m.data), qos
        )
        self.create_subscription(
            DiagnosticArray,
            contract.EPISODE,
            lambda m: self.episodes.append(contract.episode_summary(m)),
            qos,
        )
        self.create_subscription(
            Clock, contract.CLOCK, lambda m: self.clock.append(contract.stamp_ns(m.clock)), qos
        )

    def on_applied(self, msg: JointState) -> None:
        assert list(msg.name) == list(contract.JOINT_NAMES)
        self.applied[contract.stamp_ns(msg.header.stamp)] = list(msg.effort)


def scripted(actions, seen):
    """A policy that records each observation (with its stamp) and plays `actions` in order."""

    def make_act(node):
        it = iter(actions)

        def act(obs):
            seen.append(obs)
            return next(it, np.zeros(4))

        return act

    return make_act


def published(sim: SimNode) -> contract.SensorMessages:
    """The sensor messages of the sim's last step, as a subscriber decodes them."""
    return contract.to_messages(sim.last_state, sim.stamp)


def lockstep(**params):
    return [Parameter("mode", value="lockstep")] + [
        Parameter(k, value=v) for k, v in params.items()
    ]


def gym_rollout(seed, actions, episodes):
    """Observations, rewards and episode ends of a plain env: reset(seed) once, then continue."""
    env = make_env()
    obs, _ = env.reset(seed=seed)
    observations, rewards, ends = [obs], [], []
    it = iter(actions)
    while len(ends) < episodes:
        obs, reward, terminated, truncated, _ = env.step(next(it))
        observations.append(obs)
        rewards.append(float(reward))
        if terminated or truncated:
            ends.append(len(rewards))
            next(it)  # the answer to the last observation starts the next episode
            obs, _ = env.reset()
            observations.append(obs)
    return observations, rewards, ends


def test_sim_publishes_what_gymnasium_computes_across_resets(ros):
    actions = list(np.random.default_rng(3).uniform(-1, 1, (20_000, 4)).astype(np.float32))
    # The sim receives efforts in N*m: send exactly what maps back to these actions.
    actions = [
        np.asarray(contract.effort_to_action(contract.action_to_effort(a))[0]) for a in actions
    ]
    expected_obs, expected_rewards, ends = gym_rollout(11, actions, episodes=3)

    seen = []
    listener = ros.add(Listener)
    ros.add(PolicyNode, "driver", scripted(actions, seen))
    sim = ros.add(SimNode, parameter_overrides=lockstep(seed=11))
    assert ros.spin_until(lambda: len(listener.episodes) >= 3, timeout=60)
    ros.spin_for(0.2)

    n = len(expected_obs)
    assert len(seen) >= n
    np.testing.assert_allclose(np.array(seen[:n]), np.array(expected_obs), atol=1e-5, rtol=0)
    np.testing.assert_allclose(listener.rewards[: len(expected_rewards)], expected_rewards)
    assert [e.steps for e in listener.episodes[:3]] == np.diff([0, *ends]).tolist()
    assert [e.index for e in listener.episodes[:3]] == [0, 1, 2]
    assert all(e.seed == 11 for e in listener.episodes)
    assert sim.rejected_commands == 0


def test_clock_and_stamps_never_go_back_across_resets(ros):
    listener = ros.add(Listener)
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    ros.add(SimNode, parameter_overrides=lockstep(seed=2))
    assert ros.spin_until(lambda: len(listener.episodes) >= 2, timeout=60)
    steps = np.diff(listener.clock)
    assert np.all(steps == 20_000_000)  # +0.02 s per physics step, resets included


def test_bad_commands_are_rejected_without_a_step(ros):
    sim = ros.add(SimNode, parameter_overrides=lockstep())
    listener = ros.add(Listener)
    talker = ros.add(Node, "talker")
    pub = talker.create_publisher(Float64MultiArray, contract.COMMANDS, contract.COMMAND_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0)
    before = sim.physics_steps
    for bad in ([], [1.0, 2.0], [float("nan")] * 4, [0.0, float("inf"), 0.0, 0.0], [0.0] * 5):
        pub.publish(Float64MultiArray(data=bad))
    # Bytes that are no Float64MultiArray (another endianness, cut short) are rejected too.
    pub.publish(b"\x00\x00\x00\x00" + bytes(24))
    pub.publish(b"\x00\x01\x00\x00\x05")
    assert ros.spin_until(lambda: sim.rejected_commands == 7)
    assert sim.physics_steps == before and not listener.applied
    observed = contract.stamp_ns(sim.stamp)
    pub.publish(Float64MultiArray(data=[500.0, 0.0, 0.0, -80.0]))
    assert ros.spin_until(lambda: sim.physics_steps == before + 1)
    assert sim.clipped_commands == 1
    # The efforts it stepped with, stamped with the observation they answered.
    assert ros.spin_until(lambda: observed in listener.applied)
    assert listener.applied == {observed: [80.0, 0.0, 0.0, -80.0]}


def test_reset_service_and_seed_change_apply_at_next_reset(ros):
    sim = ros.add(SimNode, parameter_overrides=lockstep(seed=5))
    listener = ros.add(Listener)
    client = listener.create_client(Trigger, contract.RESET)
    assert client.wait_for_service(timeout_sec=5)
    first = published(sim).scan.ranges
    sim.set_parameters([Parameter("seed", value=5)])
    future = client.call_async(Trigger.Request())
    assert ros.spin_until(future.done)
    assert future.result().success
    assert sim.episode_index == 1
    sim.set_parameters([Parameter("seed", value=6)])
    sim.reset_episode()
    other = published(sim).scan.ranges
    sim.set_parameters([Parameter("seed", value=5)])
    sim.reset_episode()
    assert published(sim).scan.ranges == first  # the same seed gives the same terrain
    assert other != first
    assert ros.spin_until(lambda: len(listener.episodes) >= 3)
    assert {e.outcome for e in listener.episodes} == {"reset"}


@pytest.mark.slow
def test_thousands_of_resets_in_a_row(ros):
    sim = ros.add(SimNode, parameter_overrides=lockstep())
    for _ in range(100):
        sim.reset_episode()
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for _ in range(2_000):
        sim.reset_episode()
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss_before) / 1024
    assert sim.episode_index == 2_100
    assert np.isfinite(contract.to_observation(published(sim))).all()
    assert grown_mib < 10, f"memory grew {grown_mib:.0f} MiB over 2,000 resets"  # 5 KiB each
    sim.command_step(np.zeros(4, dtype=np.float32))  # and the last episode still steps
    assert sim.sim.episode_steps == 1


def test_without_auto_reset_the_sim_waits_for_reset(ros):
    sim = ros.add(SimNode, parameter_overrides=lockstep(auto_reset=False))
    listener = ros.add(Listener)
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: len(listener.episodes) == 1, timeout=30)
    steps = sim.physics_steps
    ros.spin_for(0.3)
    assert sim.physics_steps == steps and sim.episode_over
    assert sim.rejected_commands >= 1  # the answer to the last observation, not applied


@pytest.mark.parametrize("policy_first", [True, False])
def test_policy_started_before_or_after_the_sim_gets_going(ros, policy_first):
    listener = ros.add(Listener)
    if policy_first:
        ros.add(PolicyNode, "random_policy", policy_act("random"))
        ros.spin_for(0.5)
        ros.add(SimNode, parameter_overrides=lockstep(resend_period=0.2))
    else:
        ros.add(SimNode, parameter_overrides=lockstep(resend_period=0.2))
        ros.spin_for(1.0)
        ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: len(listener.rewards) > 100, timeout=20)


@pytest.mark.slow
def test_a_killed_and_restarted_sim_gets_the_running_policy_going_again(ros, tmp_path):
    """The sim process dies mid-episode (SIGKILL) and a new sim, whose stamps start over,
    takes its place: the policy that kept running answers it."""
    policy = ros.add(PolicyNode, "random_policy", policy_act("random"))
    args = ["sim", "--ros-args", "-p", "mode:=lockstep", "--log-level", "warn"]
    sim_process = Process(args, ros.domain_id, tmp_path)
    try:
        assert ros.spin_until(lambda: policy.steps > 200, timeout=30), sim_process.output()
    finally:
        sim_process.kill()
    ros.spin_for(0.3)
    before = policy.steps
    sim = ros.add(SimNode, parameter_overrides=lockstep(resend_period=0.2))
    assert ros.spin_until(lambda: sim.physics_steps > 200)
    assert policy.steps >= before + 200


def realtime(**params):
    return [Parameter("real_time_factor", value=5.0)] + [
        Parameter(k, value=v) for k, v in params.items()
    ]


def commander(ros):
    """A publisher on the sim's command topic, once the sim has subscribed."""
    pub = ros.add(Node, "talker").create_publisher(
        Float64MultiArray, contract.COMMANDS, contract.COMMAND_QOS
    )
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    return pub


def test_realtime_holds_commands_then_times_out(ros):
    sim = ros.add(
        SimNode, parameter_overrides=realtime(command_timeout=0.2, wait_for_command=False)
    )
    listener = ros.add(Listener)
    assert ros.spin_until(lambda: len(listener.rewards) > 20)  # steps with no commands at all
    commander(ros).publish(Float64MultiArray(data=[80.0, 0.0, 0.0, 0.0]))
    assert ros.spin_until(lambda: sim.sim.held[0] == 1.0)
    assert ros.spin_until(lambda: published(sim).joint_states.effort[0] != 0.0)
    # past command_timeout the motors get zero effort
    assert ros.spin_until(lambda: abs(published(sim).joint_states.effort[0]) < 1e-9)
    # ... as the applied efforts say: the command held, then none
    assert [80.0, 0.0, 0.0, 0.0] in listener.applied.values()
    assert ros.spin_until(lambda: listener.applied[max(listener.applied)] == [0.0] * 4)


def test_realtime_holds_still_until_the_first_command(ros):
    sim = ros.add(SimNode, parameter_overrides=realtime(resend_period=0.05))
    listener = ros.add(Listener)
    # The first observation is repeated for a policy that is still loading; nothing steps.
    assert ros.spin_until(lambda: len(listener.clock) >= 3)
    assert set(listener.clock) == {contract.stamp_ns(contract.stamp(1))}
    assert sim.physics_steps == 1 and not listener.rewards
    commander(ros).publish(Float64MultiArray(data=[0.0, 0.0, 0.0, 0.0]))
    assert ros.spin_until(lambda: len(listener.rewards) > 10)  # then it runs at its rate


def test_realtime_episodes_count_the_steps_no_new_command_arrived_for(ros):
    sim = ros.add(SimNode, parameter_overrides=realtime())
    listener = ros.add(Listener)
    # Until its first command the sim steps nothing (wait_for_command), so spinning is safe.
    assert ros.spin_until(lambda: sim.episode_pub.get_subscription_count() > 0)
    # Then the callbacks are called by hand, in an order that no timing decides.
    command = serialize_message(Float64MultiArray(data=[10.0, 0.0, 0.0, 0.0]))
    for arrives in (True, False, False, False, True, False, True, True, False, False):
        if arrives:
            sim.on_command(command)
        sim.on_tick()
    sim.reset_episode()  # ends the episode: its summary has the counts
    assert ros.spin_until(lambda: listener.episodes)
    summary = listener.episodes[0]
    assert (summary.outcome, summary.steps) == ("reset", 10)
    assert (summary.late_steps, summary.longest_late) == (6, 3)
    assert summary.late_runs == {3: 1, 1: 1, 2: 1}  # the last run, still held at the end, too


@pytest.mark.parametrize(
    "name, value", [("perturb.command_delay", -1), ("perturb.motor_strength", "0.5..x")]
)
def test_bad_conditions_are_a_startup_error(ros, name, value):
    from walker_ros.nodes.spin import StartupError

    with pytest.raises(StartupError, match=f"parameter {name}"):
        ros.add(SimNode, parameter_overrides=lockstep(**{name: value}))


@pytest.mark.slow
def test_the_episode_message_says_which_conditions_were_in_force(ros):
    conditions = {"perturb.motor_strength": [0.7, 0.9], "perturb.command_delay": 1}
    sim = ros.add(SimNode, parameter_overrides=lockstep(**conditions))
    listener = ros.add(Listener)
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: len(listener.episodes) >= 2, timeout=30)
    for episode in listener.episodes:
        assert episode.conditions.keys() == {"motor_strength", "command_delay"}
        assert 0.7 <= episode.conditions["motor_strength"] <= 0.9
        assert episode.conditions["command_delay"] == 1.0
    assert sim.describe_parameter("perturb.command_delay").read_only


def test_bad_mode_is_a_startup_error(ros):
    from walker_ros.nodes.spin import StartupError

    with pytest.raises(StartupError, match="mode"):
        ros.add(SimNode, parameter_overrides=[Parameter("mode", value="fast")])


def test_start_up_parameters_refuse_changes(ros):
    sim = ros.add(SimNode, parameter_overrides=lockstep())
    (result,) = sim.set_parameters([Parameter("mode", value="realtime")])
    assert not result.successful and "read-only" in result.reason
    assert sim.get_parameter("mode").value == "lockstep"
    (result,) = sim.set_parameters([Parameter("auto_reset", value=False)])
    assert result.successful


def test_the_console_shows_the_seed_and_each_episode(ros, capfd):
    """A launch user sees progress on the console: the ready line names the seed parameter
    (it said seed=None while waiting for subscribers) and each episode's return."""
    ros.add_sim("/waiting", seed=3, wait_for_subscribers=["recorder"])
    sim = ros.add_sim(seed=5)
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: sim.episode_index >= 1, timeout=30)
    err = capfd.readouterr().err
    assert "sim ready: mode=lockstep, seed=3" in err and "seed=None" not in err
    assert "episode 0: return " in err
    fresh = ros.add_sim("/fresh")
    fresh.reset_episode()  # before any step, as a trainer's first reset: no line to read
    fresh.reset_episode()
    assert fresh.episode_index == 2
    assert "0 steps" not in capfd.readouterr().err
