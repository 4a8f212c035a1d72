"""The recorder node: refuses to overwrite, subscribes to the contract's topics at start-up and
finds other topics that appear later, logs sim time with use_sim_time, closes the bag on
SIGINT/SIGTERM, and leaves a bag that `reindex` repairs after a SIGKILL."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from processes import WALKER_ROS, Process, wait_for_bag
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, String

from walker_ros import bags, contract
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.recorder import RecorderNode, type_name
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import StartupError
from walker_ros.robot import robot_model


def test_an_existing_output_is_a_startup_error_never_an_overwrite(ros, tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "keep.txt").write_text("mine")
    with pytest.raises(StartupError, match="exists already"):
        ros.add(
            RecorderNode, parameter_overrides=[Parameter("output", value=str(tmp_path / "taken"))]
        )
    assert [p.name for p in (tmp_path / "taken").iterdir()] == ["keep.txt"]


@pytest.mark.parametrize(
    "name, value, match",
    [
        ("storage", "rosbag", "storage must be one of"),
        ("compression", "lz4", "compression must be one of"),
        ("split_size", -1, "must be >= 0"),
        ("topics", ["bad topic"], "bad topic name"),
    ],
)
def test_bad_parameters_are_startup_errors(ros, tmp_path, name, value, match):
    params = [Parameter("output", value=str(tmp_path / "bag")), Parameter(name, value=value)]
    with pytest.raises(StartupError, match=match):
        ros.add(RecorderNode, parameter_overrides=params)


def test_default_output_is_a_timestamped_folder(ros, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    recorder = ros.add(RecorderNode)
    recorder.close()
    (folder,) = tmp_path.iterdir()
    assert re.fullmatch(r"walker_ros_\d{8}_\d{6}", folder.name)
    assert (folder / "metadata.yaml").is_file()


def test_topics_that_appear_later_are_found_with_their_qos(ros, tmp_path):
    out = tmp_path / "late"
    recorder = ros.add(
        RecorderNode,
        parameter_overrides=[
            Parameter("output", value=str(out)),
            Parameter("topics", value=["chatter", "/joint_states"]),
        ],
    )
    ros.spin_for(0.3)
    talker = ros.add(Node, "talker")
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = talker.create_publisher(String, "chatter", best_effort)
    assert ros.spin_until(lambda: "/chatter" in recorder.subscribed, timeout=10)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0, timeout=10)
    for i in range(20):
        pub.publish(String(data=f"hello {i}"))
        ros.spin_for(0.01)
    ros.spin_for(0.2)
    recorder.close()
    with AnyReader([out]) as reader:
        (connection,) = reader.connections
        assert connection.msgtype == "std_msgs/msg/String"
        assert connection.ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
        texts = [
            reader.deserialize(raw, connection.msgtype).data for _, _, raw in reader.messages()
        ]
    assert texts == [f"hello {i}" for i in range(20)]


def test_the_contract_topics_are_subscribed_at_start_up_with_their_types(ros, tmp_path):
    recorder = ros.add(
        RecorderNode, parameter_overrides=[Parameter("output", value=str(tmp_path / "bag"))]
    )
    expected = {
        recorder.resolve_topic_name(name): type_name(cls)
        for name, cls in contract.TOPIC_TYPES.items()
    }
    assert recorder.subscribed == expected  # before any spin: nothing waited to be discovered
    graph = ros.add(Node, "graph")
    for name, msgtype in expected.items():
        assert not graph.get_publishers_info_by_topic(name)
        assert ros.spin_until(
            lambda n=name, t=msgtype: (
                [(i.node_name, i.topic_type) for i in graph.get_subscriptions_info_by_topic(n)]
                == [("recorder", t)]
            ),
            timeout=10,
        ), name
    recorder.close()


# A run in another process that starts once the recorder's subscriptions matched (what the
# sim does when told to wait for the recorder): steps 1..N of the sensors, /clock and reward.
STEPPER = """
import sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from walker_ros import contract

rclpy.init()
node = Node("stepper")
qos = contract.STEP_QOS
sensors = [node.create_publisher(cls, topic, qos) for _, cls, topic in contract.SENSOR_TOPICS]
clock = node.create_publisher(Clock, contract.CLOCK, qos)
reward = node.create_publisher(Float64, contract.REWARD, qos)
pubs = [clock, *sensors, reward]
while not all(p.get_subscription_count() for p in pubs):
    time.sleep(0.01)
msgs = contract.new_messages()
frames = [msgs.joint_states, msgs.imu, msgs.twist, msgs.scan, *msgs.contacts]
for k in range(1, int(sys.argv[1]) + 1):
    t = contract.stamp(k)
    clock.publish(Clock(clock=t))
    for pub, msg in zip(sensors, frames):
        msg.header.stamp = t
        pub.publish(msg)
    reward.publish(Float64(data=float(k)))
assert all(p.wait_for_all_acked(Duration(seconds=20)) for p in pubs)
"""


@pytest.mark.slow
@pytest.mark.parametrize("sim_time", [False, True])
def test_a_run_started_once_the_recorder_is_ready_is_recorded_from_its_first_step(
    ros, tmp_path, sim_time
):
    """Across processes, in receive time and in sim time; `bag info` says the bag is complete."""
    out, steps = tmp_path / "run", 200
    params = [Parameter("output", value=str(out)), Parameter("use_sim_time", value=sim_time)]
    recorder = ros.add(RecorderNode, parameter_overrides=params)
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros.domain_id)}
    stepper = subprocess.Popen([sys.executable, "-c", STEPPER, str(steps)], env=env)
    try:
        assert ros.spin_until(lambda: recorder.writer.messages == 8 * steps, timeout=60)
        assert stepper.wait(timeout=30) == 0
    finally:
        if stepper.poll() is None:
            stepper.kill()
    recorder.close()
    (coverage,) = bags.step_coverage(out)
    assert coverage.complete and coverage.last == steps
    assert bags.info(out).log_time == (bags.SIM_TIME if sim_time else bags.RECEIVE_TIME)
    with AnyReader([out]) as reader:
        (joints,) = [c for c in reader.connections if c.topic == "/joint_states"]
        _, t, raw = next(reader.messages(connections=[joints]))
        stamp = contract.stamp_ns(reader.deserialize(raw, joints.msgtype).header.stamp)
    assert stamp == contract.stamp_ns(contract.stamp(1))
    assert (t == stamp) == sim_time


def test_sim_time_log_times_before_and_after_the_first_clock(ros, tmp_path):
    """Header stamps and /clock values are the log times; a message without a stamp gets the
    latest one received (0 before the first), never 1 ns, 2 ns, ...; so does one stamped in
    wall time by a node on the wall clock (a trainer without use_sim_time)."""
    out = tmp_path / "sim_time"
    params = [Parameter("output", value=str(out)), Parameter("use_sim_time", value=True)]
    recorder = ros.add(RecorderNode, parameter_overrides=params)
    node = ros.add(Node, "publisher")
    qos = contract.STEP_QOS
    reward = node.create_publisher(Float64, contract.REWARD, qos)
    clock = node.create_publisher(Clock, contract.CLOCK, qos)
    joints = node.create_publisher(JointState, contract.JOINT_STATES, qos)
    commands = node.create_publisher(Float64MultiArray, contract.COMMANDS, qos)
    progress = node.create_publisher(DiagnosticArray, contract.TRAINER_PROGRESS, qos)
    wall_stamped = DiagnosticArray()
    wall_stamped.header.stamp = node.get_clock().now().to_msg()
    joint_states = contract.new_messages().joint_states
    joint_states.header.stamp = contract.stamp(350)  # 7 s
    sent = [
        (reward, Float64(data=1.0)),
        (clock, Clock(clock=contract.stamp(250))),  # 5 s
        (reward, Float64(data=2.0)),
        (joints, joint_states),
        (commands, Float64MultiArray(data=[0.0] * 4)),
        (progress, wall_stamped),
    ]
    for n, (pub, msg) in enumerate(sent, 1):
        assert ros.spin_until(lambda p=pub: p.get_subscription_count() > 0, timeout=10)
        pub.publish(msg)
        assert ros.spin_until(lambda n=n: recorder.writer.messages == n, timeout=10)
    recorder.close()
    with AnyReader([out]) as reader:
        logged = [(c.topic, t) for c, t, _ in reader.messages()]
    seconds = 1_000_000_000
    assert logged == [
        ("/reward", 0),
        ("/clock", 5 * seconds),
        ("/reward", 5 * seconds),
        ("/joint_states", 7 * seconds),
        ("/effort_controller/commands", 7 * seconds),
        (f"/{contract.TRAINER_PROGRESS}", 7 * seconds),
    ]
    assert bags.info(out).log_time == bags.SIM_TIME


def run_walker(ros, tmp_path, out, sig):
    """A recorder process records the sim and policy of this process; then `sig` ends it.

    The loop starts only once the recorder's subscriptions matched and acknowledged an
    observation on every topic: discovery across processes takes a while, each side of a
    match on its own, and a reader that matched late gets the sim's backlog in a burst, out
    of order with the other topics (the bag's order is the order the recorder heard)."""
    recorder = Process(["recorder", "--ros-args", "-p", f"output:={out}"], ros.domain_id, tmp_path)
    try:
        assert recorder.wait_for("ready", timeout=30), recorder.output()
        sim = ros.add(
            SimNode,
            parameter_overrides=[
                Parameter("mode", value="lockstep"),
                Parameter("resend_period", value=0.2),  # then the first observation again
            ],
        )
        pubs = [sim.joint_pub, sim.imu_pub, sim.twist_pub, sim.scan_pub, *sim.contact_pubs]
        pubs += [sim.reward_pub, sim.episode_pub]
        assert ros.spin_until(lambda: all(p.get_subscription_count() for p in pubs), 20)
        matched = time.monotonic()
        assert ros.spin_until(lambda: sim.last_publish_time > matched, 20)  # a resend
        assert all(p.wait_for_all_acked(Duration(seconds=20)) for p in pubs)
        policy = ros.add(PolicyNode, "random_policy", policy_act("random"))
        assert ros.spin_until(lambda: policy.commands.get_subscription_count() >= 2, 20)
        assert ros.spin_until(lambda: sim.physics_steps > 500, timeout=60)
        # Nothing spins from here on, so the loop stands still. Once the recorder acknowledged
        # every message it holds them all, queued before its stop timer (the executor runs
        # events in order): however slow it is, the bag gets every step.
        sent = [*pubs, sim.clock_pub, sim.tf_pub, policy.commands]
        assert all(p.wait_for_all_acked(Duration(seconds=60)) for p in sent)
        if sig == signal.SIGKILL:
            steps = sim.physics_steps
            flushed = wait_for_bag(
                out, tmp_path, lambda b: bags.info(b).count("/joint_states") >= steps
            )
            assert flushed, recorder.output()
        code = recorder.stop(sig)
    finally:
        if recorder.proc.poll() is None:
            recorder.kill()
    return code, recorder.output(), sim


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_close_the_bag_completely(ros, tmp_path, sig):
    out = tmp_path / "signalled"
    code, output, sim = run_walker(ros, tmp_path, out, sig)
    assert code == 0 and "Traceback" not in output, output
    info = bags.info(out)
    (coverage,) = bags.step_coverage(out)
    assert coverage.complete and coverage.last == sim.physics_steps
    with AnyReader([out]) as reader:
        assert sum(1 for _ in reader.messages()) == info.messages
    result = bags.transitions(out)  # recorded from the first step: lockstep pairing holds
    assert len(result) > 400 and result.skipped == 0


@pytest.mark.slow
def test_after_sigkill_reindex_recovers_the_flushed_messages(ros, tmp_path):
    out = tmp_path / "killed"
    code, output, sim = run_walker(ros, tmp_path, out, signal.SIGKILL)
    assert "ready" in output
    assert code == -signal.SIGKILL
    assert not (out / "metadata.yaml").exists()
    with pytest.raises(bags.BagError, match="reindex"):
        bags.info(out)
    info = bags.reindex(out)
    assert info.count("/joint_states") >= sim.physics_steps  # (and the resends of step 1)
    assert info.log_time == bags.RECEIVE_TIME  # found from the data
    with AnyReader([out]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
    assert len(bags.transitions(out)) > 400


def test_an_existing_output_fails_the_executable_in_one_line(tmp_path):
    (tmp_path / "taken").mkdir()
    result = subprocess.run(
        [str(WALKER_ROS), "recorder", "--ros-args", "-p", f"output:={tmp_path / 'taken'}"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'taken'} exists already; bags are never overwritten"
    ]


def test_tf_and_the_latched_topics_are_recorded_by_default(ros, tmp_path):
    """/tf every step, and the URDF and /tf_static although the sim published them before the
    recorder existed (transient local, as the sim offers them)."""
    sim = ros.add(SimNode, parameter_overrides=[Parameter("mode", value="lockstep")])
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: sim.physics_steps > 20)
    out = tmp_path / "bag"
    recorder = ros.add(RecorderNode, parameter_overrides=[Parameter("output", value=str(out))])
    start = sim.physics_steps
    assert ros.spin_until(lambda: sim.physics_steps > start + 200, timeout=30)
    recorder.close()
    with AnyReader([out]) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        latched = by_topic["/robot_description"]
        assert latched.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        (urdf,) = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([latched])]
        assert urdf.data == robot_model.urdf()
        fixed = by_topic["/tf_static"]
        assert fixed.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        (feet,) = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([fixed])]
        assert [t.child_frame_id for t in feet.transforms] == list(contract.FOOT_FRAMES)
        messages = {}
        for topic in ("/tf", "/joint_states"):
            connection = by_topic[topic]
            msgs = [
                reader.deserialize(raw, connection.msgtype)
                for _, _, raw in reader.messages([connection])
            ]
            messages[topic] = msgs
    tf_stamps = [contract.stamp_ns(m.transforms[0].header.stamp) for m in messages["/tf"]]
    joint_stamps = {contract.stamp_ns(m.header.stamp) for m in messages["/joint_states"]}
    assert len(tf_stamps) > 150 and set(tf_stamps[-100:]) <= joint_stamps
    frames = {t.child_frame_id for t in messages["/tf"][-1].transforms}
    assert contract.HULL_FRAME in frames and not set(contract.FOOT_FRAMES) & frames
