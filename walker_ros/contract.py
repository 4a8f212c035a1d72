"""The topic contract: names, frames, units, QoS, and the observation <-> messages mapping.

Every node uses this module, so a name or a unit changes here and nowhere else. Axes follow
REP 103: Box2D x -> x (forward), Box2D y -> z (up); Box2D's counter-clockwise hull angle is a
negative pitch about y. `msg_docs/` describes the same contract for people.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState, LaserScan, Range

from walker_ros.walker_env import DT, RobotState, specific_force

# Names: relative, so a namespace or a remap moves a whole walker.
JOINT_STATES = "joint_states"
IMU = "hull/imu"
TWIST = "hull/twist"
SCAN = "scan"
CONTACTS = ("leg_1/contact", "leg_2/contact")
REWARD = "reward"
EPISODE = "episode"
CLOCK = "/clock"
COMMANDS = "effort_controller/commands"
RESET = "reset"
TRAINER_PROGRESS = "trainer/progress"  # one DiagnosticArray per training episode
MARKERS = "markers"  # visualization_msgs/MarkerArray, sim parameter markers_every
CAMERA = "camera/image_raw"  # sensor_msgs/Image rgb8, sim parameter camera_every

JOINT_NAMES = ("hip_1", "knee_1", "hip_2", "knee_2")
WORLD_FRAME = "odom"
HULL_FRAME = "base_link"
LIDAR_FRAME = "lidar_link"  # at the hull, gravity-aligned: x forward, y up (world x-z plane)
FOOT_FRAMES = ("leg_1_foot", "leg_2_foot")
CAMERA_FRAME = "camera"  # the env's side view, following the hull (no TF)

# Units and scales of the env (gymnasium/envs/box2d/bipedal_walker.py).
MAX_EFFORT = 80.0  # N*m, MOTORS_TORQUE: |effort| = 80 * |action|
SPEED_HIP, SPEED_KNEE = 4.0, 6.0
VIEWPORT_W, VIEWPORT_H, SCALE, FPS = 600, 400, 30.0, 50
LIDAR_RANGE = 160 / SCALE  # m
LIDAR_RAYS = 10
LIDAR_ANGLE_MIN = -math.pi / 2  # straight down, in LIDAR_FRAME
LIDAR_ANGLE_INCREMENT = 1.5 / LIDAR_RAYS
OBS_DIM, ACT_DIM = 24, 4

# Reliable publishers match reliable and best-effort (sensor_data) subscribers alike; the
# depth covers a lockstep burst so a recorder or a slow subscriber loses nothing.
STEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Markers and camera images are big (an image is 720 kB): a short history, so a lockstep burst
# costs little memory; a slow viewer skips frames instead.
VISUAL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

OUTCOMES = ("fell", "finished", "time_limit", "reset")  # reset: ended by the reset service


def stamp(step: int) -> Time:
    """The sim time of global physics step `step`: 0.02 s per step, never going back."""
    ns = step * round(DT * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(t: Time) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


# The six per-step messages an observation is rebuilt from: (field, type, topic).
SENSOR_TOPICS = (
    ("joint_states", JointState, JOINT_STATES),
    ("imu", Imu, IMU),
    ("twist", TwistStamped, TWIST),
    ("scan", LaserScan, SCAN),
    ("contact_1", Range, CONTACTS[0]),
    ("contact_2", Range, CONTACTS[1]),
)


@dataclass
class SensorMessages:
    """The six per-step messages an observation is rebuilt from."""

    joint_states: JointState
    imu: Imu
    twist: TwistStamped
    scan: LaserScan
    contacts: tuple[Range, Range]


def new_messages() -> SensorMessages:
    """A message set with the fields that never change filled in (names, frames, limits)."""
    joints = JointState(name=list(JOINT_NAMES))
    imu = Imu()
    imu.header.frame_id = HULL_FRAME
    twist = TwistStamped()
    twist.header.frame_id = WORLD_FRAME
    scan = LaserScan(
        angle_min=LIDAR_ANGLE_MIN,
        angle_max=LIDAR_ANGLE_MIN + (LIDAR_RAYS - 1) * LIDAR_ANGLE_INCREMENT,
        angle_increment=LIDAR_ANGLE_INCREMENT,
        scan_time=DT,
        range_min=0.0,
        range_max=LIDAR_RANGE,
    )
    scan.header.frame_id = LIDAR_FRAME
    contacts = []
    for frame in FOOT_FRAMES:
        contact = Range(radiation_type=Range.INFRARED, min_range=0.0, max_range=0.0)
        contact.header.frame_id = frame
        contacts.append(contact)
    return SensorMessages(joints, imu, twist, scan, (contacts[0], contacts[1]))


def fill_messages(msgs: SensorMessages, state: RobotState, t: Time) -> SensorMessages:
    """Write one physics step into `msgs` in place (the sim reuses one set: no allocations)."""
    joints = msgs.joint_states
    joints.header.stamp = t
    joints.position = state.joint_angles
    joints.velocity = state.joint_speeds
    joints.effort = state.joint_torques

    pitch = -state.hull_angle
    imu = msgs.imu
    imu.header.stamp = t
    imu.orientation.y, imu.orientation.w = math.sin(pitch / 2), math.cos(pitch / 2)
    imu.angular_velocity.y = -state.hull_angular_velocity
    imu.linear_acceleration.x, imu.linear_acceleration.z = specific_force(state)

    twist = msgs.twist
    twist.header.stamp = t
    twist.twist.linear.x, twist.twist.linear.z = state.hull_velocity
    twist.twist.angular.y = -state.hull_angular_velocity

    msgs.scan.header.stamp = t
    msgs.scan.ranges = [f * LIDAR_RANGE if f < 1.0 else math.inf for f in state.lidar_fractions]

    for contact, touching in zip(msgs.contacts, state.contacts):
        contact.header.stamp = t
        contact.range = -math.inf if touching else math.inf
    return msgs


def to_messages(state: RobotState, t: Time) -> SensorMessages:
    """The messages the sim publishes for one physics step."""
    return fill_messages(new_messages(), state, t)


def to_observation(msgs: SensorMessages) -> np.ndarray:
    """The env's 24-value observation, rebuilt exactly as `BipedalWalker.step` builds it."""
    q = msgs.imu.orientation
    hull_angle = -2.0 * math.atan2(q.y, q.w)
    angular_velocity = -msgs.imu.angular_velocity.y
    vx, vy = msgs.twist.twist.linear.x, msgs.twist.twist.linear.z
    by_name = dict(
        zip(msgs.joint_states.name, zip(msgs.joint_states.position, msgs.joint_states.velocity))
    )
    (a0, s0), (a1, s1), (a2, s2), (a3, s3) = (by_name[n] for n in JOINT_NAMES)
    c1, c2 = (1.0 if c.range == -math.inf else 0.0 for c in msgs.contacts)
    obs = [
        hull_angle,
        2.0 * angular_velocity / FPS,
        0.3 * vx * (VIEWPORT_W / SCALE) / FPS,
        0.3 * vy * (VIEWPORT_H / SCALE) / FPS,
        a0,
        s0 / SPEED_HIP,
        a1 + 1.0,
        s1 / SPEED_KNEE,
        c1,
        a2,
        s2 / SPEED_HIP,
        a3 + 1.0,
        s3 / SPEED_KNEE,
        c2,
    ]
    obs += [r / LIDAR_RANGE if math.isfinite(r) else 1.0 for r in msgs.scan.ranges]
    return np.array(obs, dtype=np.float32)


class CommandError(ValueError):
    """An effort command that cannot be applied (wrong length, NaN, inf)."""


def effort_to_action(efforts) -> tuple[np.ndarray, bool]:
    """Env action from 4 efforts in N*m, and whether any was clipped to +-80 N*m."""
    values = np.asarray(efforts, dtype=np.float64)
    if values.shape != (ACT_DIM,):
        raise CommandError(f"expected {ACT_DIM} efforts, got {values.size}")
    if not np.all(np.isfinite(values)):
        raise CommandError("efforts must be finite numbers")
    clipped = np.clip(values, -MAX_EFFORT, MAX_EFFORT)
    return (clipped / MAX_EFFORT).astype(np.float32), bool(np.any(clipped != values))


def action_to_effort(action: np.ndarray) -> list[float]:
    """4 efforts in N*m for an env action in [-1, 1]."""
    return [float(a) * MAX_EFFORT for a in np.clip(action, -1.0, 1.0)]


@dataclass(frozen=True)
class EpisodeSummary:
    index: int
    seed: int
    steps: int
    episode_return: float
    outcome: str


def episode_message(summary: EpisodeSummary, t: Time) -> DiagnosticArray:
    """An `episode` message: one DiagnosticStatus named 'episode' with typed key/values."""
    status = DiagnosticStatus(name="episode", message=summary.outcome)
    status.level = DiagnosticStatus.OK if summary.outcome != "fell" else DiagnosticStatus.WARN
    status.values = [
        KeyValue(key="index", value=str(summary.index)),
        KeyValue(key="seed", value=str(summary.seed)),
        KeyValue(key="steps", value=str(summary.steps)),
        KeyValue(key="return", value=repr(summary.episode_return)),
        KeyValue(key="outcome", value=summary.outcome),
    ]
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = t
    return msg


def episode_summary(msg: DiagnosticArray) -> EpisodeSummary:
    """Decode an `episode` message."""
    values = {kv.key: kv.value for kv in msg.status[0].values}
    return EpisodeSummary(
        index=int(values["index"]),
        seed=int(values["seed"]),
        steps=int(values["steps"]),
        episode_return=float(values["return"]),
        outcome=values["outcome"],
    )
