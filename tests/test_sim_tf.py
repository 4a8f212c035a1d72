"""The sim's /tf, /tf_static and robot_description over ROS: a complete tree every step of an
episode, consistent with joint_states and the markers; the fixed frames latched once."""

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState, LaserScan, Range
from std_msgs.msg import String
from test_robot_model import rotation, separation
from tf2_msgs.msg import TFMessage
from urdf_parser_py.urdf import URDF
from visualization_msgs.msg import MarkerArray

from walker_ros import contract
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.sim import SimNode
from walker_ros.robot import robot_model, visualization

HEADED = [(Imu, contract.IMU), (TwistStamped, contract.TWIST), (LaserScan, contract.SCAN)]
HEADED += [(Range, topic) for topic in contract.CONTACTS]


class TfListener(Node):
    """Keeps /tf, joint_states, markers and episodes by stamp, /tf_static, and every frame id
    it sees."""

    def __init__(self, **kwargs):
        super().__init__("tf_listener", **kwargs)
        self.tf: dict[int, dict[str, tuple]] = {}  # stamp -> child -> (parent, T, q)
        self.static: dict[str, tuple] = {}  # child -> (parent, T, q)
        self.static_messages = 0
        self.joints: dict[int, tuple[float, ...]] = {}
        self.markers: dict[int, MarkerArray] = {}
        self.episodes: list[tuple[int, contract.EpisodeSummary]] = []
        self.frame_ids: set[str] = set()
        qos = contract.STEP_QOS
        self.create_subscription(TFMessage, contract.TF, self.on_tf, qos)
        self.create_subscription(
            TFMessage, contract.TF_STATIC, self.on_tf_static, contract.DESCRIPTION_QOS
        )
        self.create_subscription(JointState, contract.JOINT_STATES, self.on_joints, qos)
        self.create_subscription(DiagnosticArray, contract.EPISODE, self.on_episode, qos)
        self.create_subscription(MarkerArray, contract.MARKERS, self.on_markers, qos)
        for msg_type, topic in HEADED:
            self.create_subscription(
                msg_type, topic, lambda m: self.frame_ids.add(m.header.frame_id), qos
            )

    def on_tf(self, msg: TFMessage) -> None:
        for tf in msg.transforms:
            stamp = self.tf.setdefault(contract.stamp_ns(tf.header.stamp), {})
            stamp[tf.child_frame_id] = edge(tf)

    def on_tf_static(self, msg: TFMessage) -> None:
        self.static_messages += 1
        self.static.update({tf.child_frame_id: edge(tf) for tf in msg.transforms})

    def tree(self, stamp: int) -> dict[str, tuple]:
        """The whole tree at `stamp`, as tf2 joins /tf and /tf_static."""
        return {**self.static, **self.tf[stamp]}

    def on_joints(self, msg: JointState) -> None:
        assert tuple(msg.name) == contract.JOINT_NAMES
        self.joints[contract.stamp_ns(msg.header.stamp)] = tuple(msg.position)

    def on_episode(self, msg: DiagnosticArray) -> None:
        self.episodes.append((contract.stamp_ns(msg.header.stamp), contract.episode_summary(msg)))

    def on_markers(self, msg: MarkerArray) -> None:
        for m in msg.markers:
            self.frame_ids.add(m.header.frame_id)
        self.markers[contract.stamp_ns(msg.markers[0].header.stamp)] = msg


def edge(tf) -> tuple:
    v, q = tf.transform.translation, tf.transform.rotation
    return (tf.header.frame_id, (v.x, v.y, v.z), (q.x, q.y, q.z, q.w))


def pose_in_odom(tree: dict[str, tuple], frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Walk up `tree` from `frame` to odom (KeyError if it does not get there)."""
    rot, pos = np.eye(3), np.zeros(3)
    while frame != contract.WORLD_FRAME:
        parent, translation, q = tree[frame]
        rot, pos = rotation(q) @ rot, rotation(q) @ pos + np.array(translation)
        frame = parent
    return rot, pos


def lockstep(**params) -> list[Parameter]:
    return [Parameter("mode", value="lockstep")] + [
        Parameter(k, value=v) for k, v in params.items()
    ]


def test_tf_tree_is_complete_and_consistent_for_a_whole_episode(ros):
    listener = ros.add(TfListener)
    sim = ros.add(SimNode, parameter_overrides=lockstep(seed=3, markers_every=1))
    # How far Box2D's joints drifted apart at each stamp: the TF tree is rigid, the bodies not.
    drift: dict[int, tuple[float, float]] = {}
    encode = sim.tf_encoder.encode

    def recording_encode(state, t):
        joints = sim.sim.env.unwrapped.joints
        drift[contract.stamp_ns(t)] = tuple(
            separation(joints[2 * leg]) + separation(joints[2 * leg + 1]) for leg in (0, 1)
        )
        return encode(state, t)

    sim.tf_encoder.encode = recording_encode
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: len(listener.episodes) >= 2, timeout=120)
    ros.spin_until(lambda: max(listener.tf) >= listener.episodes[1][0])

    # The second episode, all of it: its reset's observation, then one per step.
    (start, _), (end, episode) = listener.episodes[:2]
    stamps = sorted(t for t in listener.joints if start < t <= end)
    assert len(stamps) == episode.steps + 1
    frames = listener.frame_ids - {""}
    assert {contract.HULL_FRAME, contract.WORLD_FRAME, contract.LIDAR_FRAME} <= frames
    assert set(contract.FOOT_FRAMES) <= frames
    assert listener.static_messages == 1
    for shin, foot in zip(contract.SHIN_FRAMES, contract.FOOT_FRAMES):
        assert listener.static[foot] == (shin, (0.0, 0.0, -robot_model.LEG_H), (0, 0, 0, 1))
    with_markers = 0
    for t in stamps:
        assert not set(contract.FOOT_FRAMES) & set(listener.tf[t])  # only on /tf_static
        tree = listener.tree(t)
        for frame in frames:
            pose_in_odom(tree, frame)  # connected
        for leg, (thigh, shin, _) in enumerate(robot_model.LEGS):
            hip, knee = listener.joints[t][2 * leg : 2 * leg + 2]
            offset = robot_model.HIP_REFERENCE[leg]
            np.testing.assert_allclose(tree[thigh][2], robot_model.pitch(hip + offset), atol=1e-12)
            np.testing.assert_allclose(tree[shin][2], robot_model.pitch(knee), atol=1e-12)
        markers = listener.markers.get(t)
        if markers is None:
            continue  # a viewer's QoS (depth 5) may drop some; most arrive
        with_markers += 1
        parts = {(m.ns, m.id): m for m in markers.markers}
        for leg, foot in enumerate(contract.FOOT_FRAMES):
            sphere = parts[visualization.CONTACTS_NS, leg].pose.position
            _, position = pose_in_odom(tree, foot)
            error = np.linalg.norm(position - [sphere.x, sphere.y, sphere.z])
            assert error <= drift[t][leg] + 1e-5
        rot, pos = pose_in_odom(tree, contract.HULL_FRAME)
        hull = np.array([[p.x, p.y, p.z] for p in parts[visualization.HULL_NS, 0].points])
        local = (hull - pos) @ rot
        assert np.abs(local[:, 1]).max() < 1e-9  # the hull polygon lies in base_link's x-z
    assert with_markers > 0.8 * len(stamps)


def test_robot_description_is_latched_for_late_subscribers(ros):
    sim = ros.add(SimNode, parameter_overrides=lockstep())
    ros.spin_for(0.2)
    got = []
    late = ros.add(Node, "late_viewer")
    late.create_subscription(
        String, contract.ROBOT_DESCRIPTION, got.append, contract.DESCRIPTION_QOS
    )
    assert ros.spin_until(lambda: got, timeout=10)
    assert got[0].data == robot_model.urdf()
    names = [j.name for j in URDF.from_xml_string(got[0].data).joints if j.type == "revolute"]
    assert names == list(contract.JOINT_NAMES)
    assert sim.description_pub.get_subscription_count() == 1


def test_a_sim_waiting_for_its_first_command_shows_the_standing_walker_to_late_viewers(ros):
    """Realtime, before any policy: the first step's tree goes out with every resend, so RViz
    or Foxglove opened after the sim shows the robot at once."""
    params = [Parameter("mode", value="realtime"), Parameter("resend_period", value=0.05)]
    sim = ros.add(SimNode, parameter_overrides=params)
    listener = ros.add(TfListener)  # after the first step was published
    first = contract.stamp_ns(contract.stamp(1))
    assert ros.spin_until(lambda: first in listener.tf and listener.static, timeout=20)
    _, pos = pose_in_odom(listener.tree(first), contract.FOOT_FRAMES[0])
    assert sim.physics_steps == 1 and np.all(np.isfinite(pos))


def test_without_joint_tf_the_sim_leaves_the_legs_to_robot_state_publisher(ros):
    listener = ros.add(TfListener)
    ros.add(SimNode, parameter_overrides=lockstep(publish_joint_tf=False, camera_every=1000))
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    assert ros.spin_until(lambda: len(listener.tf) > 10, timeout=30)
    assert listener.static == {}  # its feet too: robot_state_publisher latches them
    for tree in listener.tf.values():
        assert {child: parent for child, (parent, _, _) in tree.items()} == {
            contract.HULL_FRAME: contract.WORLD_FRAME,
            contract.LIDAR_FRAME: contract.HULL_FRAME,
            contract.CAMERA_FRAME: contract.WORLD_FRAME,
        }
