"""The contract's per-step messages as CDR bytes: the lockstep hot path.

rclpy converts every Python message to C to publish it and back to take it: 10-60 us a message,
with nine messages a step about a third of a lockstep step. rclpy publishes bytes and raw
subscriptions take them, so the sim packs, and policies read, the CDR themselves. It is what
rmw_fastrtps and rmw_cyclonedds put on the wire (XCDR1, little-endian: each value aligned to
its own size, counted from the end of the 4-byte encapsulation header). Every other subscriber
still gets ordinary messages. tests/test_cdr.py checks the bytes against rclpy.serialization.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time

from walker_ros import contract
from walker_ros.robot import robot_model
from walker_ros.robot.walker_env import RobotState

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR, little-endian
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_CLOCK = struct.Struct("<4siI")
_FLOAT64 = struct.Struct("<4sd")


class CdrError(ValueError):
    """Bytes that are not a little-endian CDR message of the expected type."""


@dataclass
class SensorFrames:
    """The six per-step messages as CDR bytes, as raw subscriptions take them."""

    joint_states: bytes
    imu: bytes
    twist: bytes
    scan: bytes
    contacts: tuple[bytes, bytes]


class _Layout:
    """The struct format of a CDR message whose strings and sequences have fixed lengths:
    CDR's alignment becomes explicit pad bytes."""

    def __init__(self) -> None:
        self.format, self.size = "<4s", 0  # the encapsulation header, then the body

    def add(self, code: str, count: int = 1) -> None:
        width = struct.calcsize(code)
        pad = -self.size % width
        self.format += "x" * pad + f"{count}{code}"
        self.size += pad + width * count

    def header(self, frame_id: str) -> tuple[int, bytes]:
        """A std_msgs/Header; returns what to pack after its stamp (the frame id)."""
        self.add("i")
        self.add("I")
        return self.string(frame_id)

    def string(self, text: str) -> tuple[int, bytes]:
        """A string; returns what to pack for it (its length with the NUL, its bytes)."""
        data = text.encode() + b"\0"
        self.add("I")
        self.add("s", len(data))
        return len(data), data

    def sequence(self, code: str, count: int) -> None:
        self.add("I")
        self.add(code, count)


class StepEncoder:
    """Packs a physics step's six sensor messages as `contract.fill_messages` fills them.

    Frames, names, limits and covariances come from `contract.new_messages()`."""

    def __init__(self) -> None:
        template = contract.new_messages()
        joints, imu, scan = template.joint_states, template.imu, template.scan
        layout = _Layout()
        self.joint_head = (*layout.header(joints.header.frame_id), len(joints.name))
        layout.add("I")
        for name in joints.name:
            self.joint_head += layout.string(name)
        self.joint_count = len(joints.name)
        for _ in ("position", "velocity", "effort"):
            layout.sequence("d", self.joint_count)
        self.joint_states = struct.Struct(layout.format)

        layout = _Layout()
        self.imu_frame = layout.header(imu.header.frame_id)
        layout.add("d", 4 + 9 + 3 + 9 + 3 + 9)  # each vector, then its covariance
        self.covariances = (
            tuple(imu.orientation_covariance),
            tuple(imu.angular_velocity_covariance),
            tuple(imu.linear_acceleration_covariance),
        )
        self.imu = struct.Struct(layout.format)

        layout = _Layout()
        self.twist_frame = layout.header(template.twist.header.frame_id)
        layout.add("d", 6)
        self.twist = struct.Struct(layout.format)

        layout = _Layout()
        limits = (scan.angle_min, scan.angle_max, scan.angle_increment, scan.time_increment)
        limits += (scan.scan_time, scan.range_min, scan.range_max)
        self.scan_head = (*layout.header(scan.header.frame_id), *limits, contract.LIDAR_RAYS)
        layout.add("f", len(limits))
        layout.sequence("f", contract.LIDAR_RAYS)  # ranges
        layout.sequence("f", 0)  # intensities
        self.scan = struct.Struct(layout.format)

        self.contacts = []  # (struct, what to pack before the range, what after)
        for contact in template.contacts:
            layout = _Layout()
            head = (*layout.header(contact.header.frame_id), contact.radiation_type)
            head += (contact.field_of_view, contact.min_range, contact.max_range)
            layout.add("B")
            layout.add("f", 5)
            self.contacts.append((struct.Struct(layout.format), head, contact.variance))

    def encode(self, state: RobotState, t: Time) -> SensorFrames:
        r = contract.sensor_reading(state)
        stamp = (ENCAPSULATION, t.sec, t.nanosec)
        n = self.joint_count
        joint_values = (n, *r.positions, n, *r.velocities, n, *r.efforts)
        orientation_cov, angular_cov, acceleration_cov = self.covariances
        imu_values = (*r.orientation, *orientation_cov, *r.angular_velocity, *angular_cov)
        imu_values += (*r.linear_acceleration, *acceleration_cov)
        (pack_1, head_1, variance_1), (pack_2, head_2, variance_2) = self.contacts
        range_1, range_2 = r.contact_ranges
        return SensorFrames(
            self.joint_states.pack(*stamp, *self.joint_head, *joint_values),
            self.imu.pack(*stamp, *self.imu_frame, *imu_values),
            self.twist.pack(*stamp, *self.twist_frame, *r.linear_velocity, *r.angular_velocity),
            self.scan.pack(*stamp, *self.scan_head, *r.ranges, 0),
            (
                pack_1.pack(*stamp, *head_1, range_1, variance_1),
                pack_2.pack(*stamp, *head_2, range_2, variance_2),
            ),
        )


class TfEncoder:
    """Packs `robot_model.transforms` of a step, less the fixed ones (on `/tf_static`), as a
    tf2_msgs/TFMessage: one struct, since the frames (and so every string's length) are fixed
    once `joints` and `camera` are."""

    def __init__(self, joints: bool = True, camera: bool = False) -> None:
        self.joints, self.camera = joints, camera
        layout = _Layout()
        layout.add("I")  # the transforms' count
        self.heads = []  # what to pack after each stamp: the frame id, the child frame id
        for parent, child in robot_model.frames(joints, camera, fixed=False):
            self.heads.append((*layout.header(parent), *layout.string(child)))
            layout.add("d", 7)  # translation, rotation
        self.struct = struct.Struct(layout.format)

    def encode(self, state: RobotState, t: Time) -> bytes:
        values: list = [ENCAPSULATION, len(self.heads)]
        sec, nanosec = t.sec, t.nanosec
        moving = robot_model.transforms(state, self.joints, self.camera, fixed=False)
        for head, tf in zip(self.heads, moving):
            values += (sec, nanosec, *head, *tf.translation, *tf.rotation)
        return self.struct.pack(*values)


class AppliedEncoder:
    """Packs an `effort_controller/applied` sensor_msgs/JointState: the joint names and their
    efforts, no positions or velocities."""

    def __init__(self) -> None:
        layout = _Layout()
        self.head = (*layout.header(""), len(contract.JOINT_NAMES))
        layout.add("I")
        for name in contract.JOINT_NAMES:
            self.head += layout.string(name)
        layout.add("I", 2)  # position and velocity: empty (nothing to align)
        layout.sequence("d", contract.ACT_DIM)
        self.struct = struct.Struct(layout.format)

    def encode(self, efforts: Sequence[float], t: Time) -> bytes:
        return self.struct.pack(
            ENCAPSULATION, t.sec, t.nanosec, *self.head, 0, 0, len(efforts), *efforts
        )


def clock(t: Time) -> bytes:
    """A rosgraph_msgs/Clock."""
    return _CLOCK.pack(ENCAPSULATION, t.sec, t.nanosec)


def float64(value: float) -> bytes:
    """A std_msgs/Float64."""
    return _FLOAT64.pack(ENCAPSULATION, value)


def float64_array(values: Sequence[float]) -> bytes:
    """A std_msgs/Float64MultiArray with an empty layout (what the policies send)."""
    # No dims, data_offset 0, the data count, 4 pad bytes to align the doubles to 8.
    return struct.pack(f"<4sIII4x{len(values)}d", ENCAPSULATION, 0, 0, len(values), *values)


# Reading. Each reader raises CdrError for bytes that are not what it expects.


def _check(data: bytes) -> None:
    if data[:2] != ENCAPSULATION[:2]:
        raise CdrError(f"not little-endian CDR (encapsulation {bytes(data[:4]).hex()})")


def _align(offset: int, width: int) -> int:
    return offset + -offset % width


def _after_header(data: bytes) -> int:
    """Where the fields after a leading std_msgs/Header start, as an offset in the body."""
    return 12 + _U32.unpack_from(data, 12)[0]


def _doubles(data: bytes, offset: int) -> tuple[tuple[float, ...], int]:
    """A float64 sequence at body `offset`, and the offset after it."""
    offset = _align(offset, 4)
    (count,) = _U32.unpack_from(data, 4 + offset)
    if count == 0:
        return (), offset + 4  # no element, so no alignment: the message may end here
    offset = _align(offset + 4, 8)
    return struct.unpack_from(f"<{count}d", data, 4 + offset), offset + 8 * count


def stamp_ns(data: bytes) -> int:
    """The stamp, in ns, of a message that starts with a std_msgs/Header."""
    _check(data)
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
    except struct.error as err:
        raise CdrError(f"truncated message: {err}") from None
    return sec * 1_000_000_000 + nanosec


def _joints(data: bytes) -> dict[str, tuple[float, float]]:
    """(position, velocity) by joint name, from a JointState."""
    offset = _align(_after_header(data), 4)
    (count,) = _U32.unpack_from(data, 4 + offset)
    offset += 4
    names = []
    for _ in range(count):
        offset = _align(offset, 4)
        (length,) = _U32.unpack_from(data, 4 + offset)
        names.append(bytes(data[8 + offset : 7 + offset + length]).decode())
        offset += 4 + length
    positions, offset = _doubles(data, offset)
    velocities, _ = _doubles(data, offset)
    return dict(zip(names, zip(positions, velocities)))


def _range(data: bytes) -> float:
    """A Range's range: after radiation_type, field_of_view, min_range and max_range."""
    return struct.unpack_from("<f", data, 4 + _align(_after_header(data) + 1, 4) + 12)[0]


def to_observation(frames: SensorFrames) -> np.ndarray:
    """`contract.to_observation`, read straight from the six messages' bytes."""
    imu, twist, scan = frames.imu, frames.twist, frames.scan
    for data in (frames.joint_states, imu, twist, scan, *frames.contacts):
        _check(data)
    try:
        orientation = _align(_after_header(imu), 8)
        _, q_y, _, q_w = struct.unpack_from("<4d", imu, 4 + orientation)
        angular_velocity_y = struct.unpack_from("<d", imu, 4 + orientation + 8 * (4 + 9 + 1))[0]
        vx, _, vz = struct.unpack_from("<3d", twist, 4 + _align(_after_header(twist), 8))
        rays = _align(_after_header(scan), 4) + 7 * 4  # after angle_min ... range_max
        (count,) = _U32.unpack_from(scan, 4 + rays)
        return contract.observation_from(
            q_y,
            q_w,
            angular_velocity_y,
            vx,
            vz,
            _joints(frames.joint_states),
            (_range(frames.contacts[0]), _range(frames.contacts[1])),
            struct.unpack_from(f"<{count}f", scan, 8 + rays),
        )
    except (struct.error, KeyError, ValueError) as err:  # KeyError: a joint name is missing
        raise CdrError(f"malformed sensor message: {err!r}") from None


def float64_data(data: bytes) -> float:
    """The value of a std_msgs/Float64."""
    _check(data)
    try:
        return _FLOAT64.unpack_from(data)[1]
    except struct.error as err:
        raise CdrError(f"truncated Float64: {err}") from None


def float64_array_data(data: bytes) -> tuple[float, ...]:
    """The data of a std_msgs/Float64MultiArray; its layout is skipped."""
    _check(data)
    try:
        (dims,) = _U32.unpack_from(data, 4)
        offset = 4
        for _ in range(dims):  # label (a string), size, stride
            offset = _align(offset, 4)
            offset += 4 + _U32.unpack_from(data, 4 + offset)[0]
            offset = _align(offset, 4) + 8
        values, _ = _doubles(data, _align(offset, 4) + 4)  # after data_offset
    except struct.error as err:
        raise CdrError(f"truncated Float64MultiArray: {err}") from None
    return values
