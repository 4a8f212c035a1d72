"""The CDR the sim publishes and the policies read equals what rclpy serializes."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import TransformStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from tf2_msgs.msg import TFMessage

from walker_ros import cdr, contract
from walker_ros.nodes.policy import StampSync
from walker_ros.robot import robot_model
from walker_ros.robot.walker_env import WalkerSim


def states(episodes=2, seed=3):
    """Robot states of whole random episodes (falls, contacts, lidar misses and hits)."""
    sim = WalkerSim()
    rng = np.random.default_rng(seed)
    step, done = sim.reset(seed=seed), 0
    while done < episodes:
        yield step.state
        if step.done:
            done += 1
            step = sim.reset()
        else:
            step = sim.step(rng.uniform(-1, 1, 4).astype(np.float32))


def as_frames(msgs: contract.SensorMessages) -> cdr.SensorFrames:
    return cdr.SensorFrames(
        *(bytes(serialize_message(m)) for m in (msgs.joint_states, msgs.imu, msgs.twist)),
        bytes(serialize_message(msgs.scan)),
        tuple(bytes(serialize_message(c)) for c in msgs.contacts),
    )


@pytest.mark.slow
def test_encoder_bytes_decode_to_the_contract_messages_over_whole_episodes():
    """rclpy decodes the bytes to exactly the messages fill_messages builds, and they are as
    long as rclpy's own (its pad bytes are uninitialised memory, so bytes can't be compared)."""
    encoder = cdr.StepEncoder()
    for n, state in enumerate(states()):
        t = contract.stamp(n + 12345)
        frames = encoder.encode(state, t)
        msgs = contract.to_messages(state, t)
        pairs = zip(
            (frames.joint_states, frames.imu, frames.twist, frames.scan, *frames.contacts),
            (msgs.joint_states, msgs.imu, msgs.twist, msgs.scan, *msgs.contacts),
        )
        for data, msg in pairs:
            theirs = serialize_message(msg)  # float32 fields round as on the wire
            assert deserialize_message(data, type(msg)) == deserialize_message(theirs, type(msg))
            assert len(data) == len(theirs)


def test_observation_from_bytes_equals_observation_from_messages():
    encoder = cdr.StepEncoder()
    for n, state in enumerate(states(episodes=1)):
        msgs = contract.to_messages(state, contract.stamp(n))
        frames = encoder.encode(state, contract.stamp(n))
        np.testing.assert_array_equal(cdr.to_observation(frames), contract.to_observation(msgs))


def test_reader_takes_messages_other_publishers_fill_differently():
    """Another publisher's joint order, frame ids and lengths: read by name and offset."""
    state = next(states(episodes=1))
    msgs = contract.to_messages(state, contract.stamp(1))
    expected = contract.to_observation(msgs)
    order = [2, 0, 3, 1]
    joints = msgs.joint_states
    msgs.joint_states = JointState(
        name=[joints.name[i] for i in order],
        position=[joints.position[i] for i in order],
        velocity=[joints.velocity[i] for i in order],
    )  # no efforts: an empty sequence
    msgs.joint_states.header = joints.header
    for msg in (msgs.imu, msgs.twist, msgs.scan, *msgs.contacts):
        msg.header.frame_id = "a_much_longer_frame_name"
    np.testing.assert_array_equal(cdr.to_observation(as_frames(msgs)), expected)


def test_small_messages_equal_rclpy_serialization():
    t = contract.stamp(77)
    assert cdr.clock(t) == bytes(serialize_message(Clock(clock=t)))  # no pad bytes in these
    assert cdr.float64(-1.25) == bytes(serialize_message(Float64(data=-1.25)))
    efforts = [80.0, -3.5, 0.0, 1e-9]
    decoded = deserialize_message(cdr.float64_array(efforts), Float64MultiArray)
    assert list(decoded.data) == efforts and decoded.layout == Float64MultiArray().layout
    assert cdr.float64_data(cdr.float64(2.5)) == 2.5
    stamp = bytes(
        serialize_message(
            Range(header=contract.to_messages(next(states(episodes=1)), t).contacts[0].header)
        )
    )
    assert cdr.stamp_ns(stamp) == contract.stamp_ns(t)


def test_applied_efforts_equal_rclpy_serialization():
    t = contract.stamp(1234567)
    efforts = [80.0, -3.5, 0.0, -80.0]
    expected = JointState(name=list(contract.JOINT_NAMES), effort=efforts)
    expected.header.stamp = t
    data = cdr.AppliedEncoder().encode(efforts, t)
    assert deserialize_message(data, JointState) == expected


@pytest.mark.parametrize("data", [[], [1.0], [80.0, -80.0, 0.5, math.nan], list(range(7))])
@pytest.mark.parametrize("dims", [0, 2])
def test_command_reader_takes_any_layout(data, dims):
    msg = Float64MultiArray(data=[float(x) for x in data])
    msg.layout.dim = [MultiArrayDimension(label="joint" * i, size=4, stride=4) for i in range(dims)]
    msg.layout.data_offset = 3
    values = cdr.float64_array_data(bytes(serialize_message(msg)))
    np.testing.assert_array_equal(values, data)


@pytest.mark.parametrize(
    "data",
    [b"", b"\x00\x01", b"\x00\x00\x00\x00" + bytes(40), b"\x00\x01\x00\x00\xff\xff\xff\xff"],
    ids=["empty", "header only", "big-endian", "truncated"],
)
def test_malformed_bytes_are_cdr_errors(data):
    with pytest.raises(cdr.CdrError):
        cdr.float64_array_data(data)
    with pytest.raises(cdr.CdrError):
        cdr.float64_data(data)
    frames = as_frames(contract.to_messages(next(states(episodes=1)), contract.stamp(1)))
    frames.scan = data
    with pytest.raises(cdr.CdrError):
        cdr.to_observation(frames)


def test_stamp_sync_bundles_one_stamp_and_drops_older_ones():
    encoder = cdr.StepEncoder()
    got = []
    sync = StampSync(lambda t, frames: got.append((t, frames)))
    state = next(states(episodes=1))
    old, new = encoder.encode(state, contract.stamp(1)), encoder.encode(state, contract.stamp(2))

    def by_field(f):
        return dict(zip(StampSync.FIELDS, [f.joint_states, f.imu, f.twist, f.scan, *f.contacts]))

    for field, data in list(by_field(old).items())[:3]:
        sync.add(field, data)
    for field, data in by_field(new).items():
        sync.add(field, data)
    assert got == [(contract.stamp_ns(contract.stamp(2)), new)]
    assert sync.pending == {}  # the incomplete older stamp went with it


@pytest.mark.parametrize("joints", [True, False])
@pytest.mark.parametrize("camera", [False, True])
def test_tf_bytes_decode_to_the_robot_model_transforms(joints, camera):
    """rclpy decodes TfEncoder's bytes to the TFMessage of robot_model.transforms less the
    fixed ones (on /tf_static), as long."""
    encoder = cdr.TfEncoder(joints, camera)
    for n, state in enumerate(states(episodes=1)):
        t = contract.stamp(n + 999)
        expected = TFMessage()
        for tf in robot_model.transforms(state, joints, camera, fixed=False):
            msg = TransformStamped(child_frame_id=tf.child)
            msg.header.stamp, msg.header.frame_id = t, tf.parent
            v, q = msg.transform.translation, msg.transform.rotation
            v.x, v.y, v.z = tf.translation
            q.x, q.y, q.z, q.w = tf.rotation
            expected.transforms.append(msg)
        data = encoder.encode(state, t)
        assert deserialize_message(data, TFMessage) == expected
        assert len(data) == len(serialize_message(expected))
