"""The topic contract: names, frames, units, QoS, and the observation <-> messages mapping.

Every node uses this module, so a name or a unit changes here and nowhere else. Axes follow
REP 103: Box2D x -> x (forward), Box2D y -> z (up); Box2D's counter-clockwise hull angle is a
negative pitch about y. `msg_docs/` describes the same contract for people.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TransformStamped, TwistStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, Imu, JointState, LaserScan, Range
from std_msgs.msg import Float64, Float64MultiArray, String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from walker_ros.robot.walker_env import DT, RobotState, specific_force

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
# sensor_msgs/JointState, one a physics step: the efforts the motors were given for the step
# from the stamped observation (after clipping, command timeouts and perturb.*). Unlike a
# command, it carries the stamp: a bag's export pairs actions with it exactly.
APPLIED = "effort_controller/applied"
RESET = "reset"
TRAINER_PROGRESS = "trainer/progress"  # one DiagnosticArray per training episode
MARKERS = "markers"  # visualization_msgs/MarkerArray, sim parameter markers_every
CAMERA = "camera/image_raw"  # sensor_msgs/Image rgb8, sim parameter camera_every
# tf2_msgs/TFMessage every step. Absolute, where tf2 listens: a namespaced walker that shares
# a domain with others remaps it (`/tf:=tf`, as launch/train.launch.py does).
TF = "/tf"
# The transforms that never change (each foot on its shin, a fixed URDF joint), latched once at
# start-up as robot_state_publisher does; remapped with /tf.
TF_STATIC = "/tf_static"
ROBOT_DESCRIPTION = "robot_description"  # std_msgs/String: the URDF (walker_ros.robot.robot_model)

JOINT_NAMES = ("hip_1", "knee_1", "hip_2", "knee_2")
WORLD_FRAME = "odom"
HULL_FRAME = "base_link"
LIDAR_FRAME = "lidar_link"  # at the hull, gravity-aligned: x forward, y up (world x-z plane)
THIGH_FRAMES = ("leg_1_thigh", "leg_2_thigh")  # URDF links: each at its hip joint
SHIN_FRAMES = ("leg_1_shin", "leg_2_shin")  # each at its knee joint
FOOT_FRAMES = ("leg_1_foot", "leg_2_foot")  # the middle of each sole
CAMERA_FRAME = "camera"  # the env's side view (optical axes), following the hull along x

# Units and scales of the env (gymnasium/envs/box2d/bipedal_walker.py).
MAX_EFFORT = 80.0  # N*m, MOTORS_TORQUE: |effort| = 80 * |action|
SPEED_HIP, SPEED_KNEE = 4.0, 6.0
VIEWPORT_W, VIEWPORT_H, SCALE, FPS = 600, 400, 30.0, 50
LIDAR_RANGE = 160 / SCALE  # m
LIDAR_RAYS = 10
LIDAR_ANGLE_MIN = -math.pi / 2  # straight down, in LIDAR_FRAME
LIDAR_ANGLE_INCREMENT = 1.5 / LIDAR_RAYS
OBS_DIM, ACT_DIM = 24, 4
Act = Callable[[np.ndarray], np.ndarray]  # a policy: observation in, action out

# Reliable publishers match reliable and best-effort (sensor_data) subscribers alike. KEEP_LAST
# lets a reliable writer overwrite what a slow reader has not acknowledged: the depth covers
# about a second of lockstep, so a recorder in another process loses nothing (100 lost some).
STEP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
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
# robot_description and /tf_static are latched, as robot_state_publisher's: a late RViz still
# gets the URDF and the fixed frames.
DESCRIPTION_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
LATCHED_TOPICS = (ROBOT_DESCRIPTION, TF_STATIC.lstrip("/"))  # by their last name: DESCRIPTION_QOS

OUTCOMES = ("fell", "finished", "time_limit", "reset")  # reset: ended by the reset service


def stamp(step: int) -> Time:
    """The sim time of global physics step `step`: 0.02 s per step, never going back."""
    ns = step * round(DT * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_ns(t: Time) -> int:
    return t.sec * 1_000_000_000 + t.nanosec


def step_of(ns: int) -> int:
    """The global physics step a stamp (in ns) is of: stamp()'s inverse."""
    return round(ns / round(DT * 1e9))


# The six per-step messages an observation is rebuilt from: (field, type, topic).
SENSOR_TOPICS = (
    ("joint_states", JointState, JOINT_STATES),
    ("imu", Imu, IMU),
    ("twist", TwistStamped, TWIST),
    ("scan", LaserScan, SCAN),
    ("contact_1", Range, CONTACTS[0]),
    ("contact_2", Range, CONTACTS[1]),
)
# Every topic of the contract and its type: what a recorder subscribes to before any publisher.
TOPIC_TYPES = {
    **{topic: cls for _, cls, topic in SENSOR_TOPICS},
    REWARD: Float64,
    EPISODE: DiagnosticArray,
    CLOCK: Clock,
    COMMANDS: Float64MultiArray,
    APPLIED: JointState,
    MARKERS: MarkerArray,
    CAMERA: Image,
    TRAINER_PROGRESS: DiagnosticArray,
    TF: TFMessage,
    TF_STATIC: TFMessage,
    ROBOT_DESCRIPTION: String,
}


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


class SensorReading(NamedTuple):
    """What the six sensor messages say about one step, in ROS units and axes.

    `fill_messages` writes it into messages and `walker_ros.cdr` into CDR bytes, so the physics
    map to the topics here only. Frames, names, limits and covariances are `new_messages`'."""

    positions: tuple[float, ...]
    velocities: tuple[float, ...]
    efforts: tuple[float, ...]
    orientation: tuple[float, float, float, float]  # x, y, z, w
    angular_velocity: tuple[float, float, float]  # the IMU's and the twist's
    linear_acceleration: tuple[float, float, float]
    linear_velocity: tuple[float, float, float]
    ranges: list[float]
    contact_ranges: tuple[float, float]


def sensor_reading(state: RobotState) -> SensorReading:
    """The robot state in the contract's units and axes (REP 103, REP 117 for misses)."""
    pitch = -state.hull_angle
    ax, az = specific_force(state)
    vx, vz = state.hull_velocity
    c1, c2 = state.contacts
    return SensorReading(
        positions=state.joint_angles,
        velocities=state.joint_speeds,
        efforts=state.joint_torques,
        orientation=(0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)),
        angular_velocity=(0.0, -state.hull_angular_velocity, 0.0),
        linear_acceleration=(ax, 0.0, az),
        linear_velocity=(vx, 0.0, vz),
        ranges=[f * LIDAR_RANGE if f < 1.0 else math.inf for f in state.lidar_fractions],
        contact_ranges=(-math.inf if c1 else math.inf, -math.inf if c2 else math.inf),
    )


def _set_xyz(vector, values: tuple[float, float, float]) -> None:
    vector.x, vector.y, vector.z = values


def fill_messages(msgs: SensorMessages, state: RobotState, t: Time) -> SensorMessages:
    """Write one physics step into `msgs` in place (the frames and names stay)."""
    r = sensor_reading(state)
    joints = msgs.joint_states
    joints.header.stamp = t
    joints.position = r.positions
    joints.velocity = r.velocities
    joints.effort = r.efforts

    imu = msgs.imu
    imu.header.stamp = t
    q = imu.orientation
    q.x, q.y, q.z, q.w = r.orientation
    _set_xyz(imu.angular_velocity, r.angular_velocity)
    _set_xyz(imu.linear_acceleration, r.linear_acceleration)

    twist = msgs.twist
    twist.header.stamp = t
    _set_xyz(twist.twist.linear, r.linear_velocity)
    _set_xyz(twist.twist.angular, r.angular_velocity)

    msgs.scan.header.stamp = t
    msgs.scan.ranges = r.ranges

    for contact, value in zip(msgs.contacts, r.contact_ranges):
        contact.header.stamp = t
        contact.range = value
    return msgs


def tf_message(edges, t: Time) -> TFMessage:
    """A TFMessage of (parent, child, translation, rotation as x, y, z, w) edges, stamped `t`."""
    msg = TFMessage()
    for parent, child, translation, rotation in edges:
        tf = TransformStamped(child_frame_id=child)
        tf.header.frame_id, tf.header.stamp = parent, t
        _set_xyz(tf.transform.translation, translation)
        q = tf.transform.rotation
        q.x, q.y, q.z, q.w = rotation
        msg.transforms.append(tf)
    return msg


def to_messages(state: RobotState, t: Time) -> SensorMessages:
    """The messages the sim publishes for one physics step."""
    return fill_messages(new_messages(), state, t)


def to_observation(msgs: SensorMessages) -> np.ndarray:
    """The env's 24-value observation, rebuilt exactly as `BipedalWalker.step` builds it."""
    q = msgs.imu.orientation
    twist = msgs.twist.twist.linear
    joints = msgs.joint_states
    return observation_from(
        q.y,
        q.w,
        msgs.imu.angular_velocity.y,
        twist.x,
        twist.z,
        dict(zip(joints.name, zip(joints.position, joints.velocity))),
        (msgs.contacts[0].range, msgs.contacts[1].range),
        msgs.scan.ranges,
    )


def observation_from(
    q_y: float,
    q_w: float,
    angular_velocity_y: float,
    vx: float,
    vz: float,
    joints: dict[str, tuple[float, float]],
    contact_ranges: tuple[float, float],
    ranges: Iterable[float],
) -> np.ndarray:
    """The observation from the sensor values, however they were read (messages or CDR)."""
    (a0, s0), (a1, s1), (a2, s2), (a3, s3) = (joints[n] for n in JOINT_NAMES)
    obs = [
        -2.0 * math.atan2(q_y, q_w),
        2.0 * -angular_velocity_y / FPS,
        0.3 * vx * (VIEWPORT_W / SCALE) / FPS,
        0.3 * vz * (VIEWPORT_H / SCALE) / FPS,
        a0,
        s0 / SPEED_HIP,
        a1 + 1.0,
        s1 / SPEED_KNEE,
        1.0 if contact_ranges[0] == -math.inf else 0.0,
        a2,
        s2 / SPEED_HIP,
        a3 + 1.0,
        s3 / SPEED_KNEE,
        1.0 if contact_ranges[1] == -math.inf else 0.0,
    ]
    obs += [r / LIDAR_RANGE if math.isfinite(r) else 1.0 for r in ranges]
    return np.array(obs, dtype=np.float32)


def state_observation(state: RobotState) -> np.ndarray:
    """The observation a policy rebuilds from the messages of `state`, without making them."""
    r = sensor_reading(state)
    return observation_from(
        r.orientation[1],
        r.orientation[3],
        r.angular_velocity[1],
        r.linear_velocity[0],
        r.linear_velocity[2],
        dict(zip(JOINT_NAMES, zip(r.positions, r.velocities))),
        r.contact_ranges,
        np.asarray(r.ranges, dtype=np.float32).tolist(),  # LaserScan ranges are float32
    )


class CommandError(ValueError):
    """An effort command that cannot be applied (wrong length, NaN, inf)."""


def effort_to_action(efforts) -> tuple[np.ndarray, bool]:
    """Env action from 4 efforts in N*m, and whether any was clipped to +-80 N*m."""
    if len(efforts) != ACT_DIM:  # plain floats: numpy costs more than the rest of it here
        raise CommandError(f"expected {ACT_DIM} efforts, got {len(efforts)}")
    values = [float(e) for e in efforts]
    if not all(map(math.isfinite, values)):
        raise CommandError("efforts must be finite numbers")
    clipped = [min(max(e, -MAX_EFFORT), MAX_EFFORT) for e in values]
    return np.array([e / MAX_EFFORT for e in clipped], dtype=np.float32), clipped != values


def action_to_effort(action: np.ndarray) -> list[float]:
    """4 efforts in N*m for an env action in [-1, 1]."""
    return [min(max(a, -1.0), 1.0) * MAX_EFFORT for a in np.asarray(action).tolist()]


CONDITION_KEY = "perturb."  # episode key/values of the conditions in force (sim parameters)


@dataclass(frozen=True)
class EpisodeSummary:
    index: int
    seed: int
    steps: int  # physics steps
    episode_return: float
    outcome: str
    conditions: dict[str, float] = field(default_factory=dict)  # those not nominal
    # Realtime: physics steps no new command had arrived for (the motors held the last one),
    # and the longest run of them; lockstep: 0.
    late_steps: int = 0
    longest_late: int = 0
    late_runs: dict[int, int] = field(default_factory=dict)  # run length -> how many runs
    terrain: str = ""  # "normal" or "hardcore" ("": not known, a bag from before it was sent)
    obstacles: dict[str, int] = field(default_factory=dict)  # hardcore: "stump" -> how many
    fell_at: str = ""  # a fall on hardcore: the obstacle the hull had reached ("" if none)

    def console_line(self) -> str:
        """The sim's line on the console: the return, how it ended, and late commands."""
        where = f" at {self.fell_at}" if self.fell_at else ""
        line = (
            f"episode {self.index}: return {self.episode_return:.1f} "
            f"({self.outcome}{where}, {self.steps} steps)"
        )
        if self.late_steps:
            steps = "step" if self.late_steps == 1 else "steps"
            line += (
                f"; no new command for {self.late_steps} {steps}, "
                f"{self.longest_late} in a row at most"
            )
        return line


def format_counts(counts: dict) -> str:
    """Counts as the message carries them: "1:40 2:7", keys ascending ("" for none)."""
    return " ".join(f"{key}:{count}" for key, count in sorted(counts.items()))


def parse_counts(text: str, key: type = int) -> dict:
    """The inverse of `format_counts`."""
    pairs = (item.split(":") for item in text.split())
    return {key(name): int(count) for name, count in pairs}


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
        KeyValue(key="late_steps", value=str(summary.late_steps)),
        KeyValue(key="longest_late", value=str(summary.longest_late)),
        KeyValue(key="late_runs", value=format_counts(summary.late_runs)),
        KeyValue(key="terrain", value=summary.terrain),
        KeyValue(key="obstacles", value=format_counts(summary.obstacles)),
        KeyValue(key="fell_at", value=summary.fell_at),
    ]
    status.values += [
        KeyValue(key=CONDITION_KEY + name, value=repr(value))
        for name, value in summary.conditions.items()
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
        conditions={
            k.removeprefix(CONDITION_KEY): float(v)
            for k, v in values.items()
            if k.startswith(CONDITION_KEY)
        },
        late_steps=int(values.get("late_steps", 0)),  # bags from before they existed: 0
        longest_late=int(values.get("longest_late", 0)),
        late_runs=parse_counts(values.get("late_runs", "")),
        terrain=values.get("terrain", ""),
        obstacles=parse_counts(values.get("obstacles", ""), str),
        fell_at=values.get("fell_at", ""),
    )
