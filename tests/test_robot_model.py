"""The URDF and the TF tree against the env's own Box2D bodies and joints."""

import math

import numpy as np
import pytest
from urdf_parser_py.urdf import URDF

from walker_ros import contract
from walker_ros.robot import robot_model, visualization
from walker_ros.robot.walker_env import WalkerSim

LEG_H = robot_model.LEG_H


def rotation(q) -> np.ndarray:
    """The rotation matrix of a quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rpy_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_rotation(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


def world_poses(transforms) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each frame's (rotation, position) in odom; every parent comes before its children."""
    poses = {contract.WORLD_FRAME: (np.eye(3), np.zeros(3))}
    for tf in transforms:
        rot, pos = poses[tf.parent]
        poses[tf.child] = (rot @ rotation(tf.rotation), pos + rot @ np.array(tf.translation))
    return poses


def box2d(x: float, y: float) -> np.ndarray:
    """A Box2D world point in odom (REP 103: Box2D y -> z)."""
    return np.array([x, 0.0, y])


def separation(joint) -> float:
    """How far Box2D let a joint's two anchors drift apart (its solver is soft)."""
    return float(np.hypot(*(np.array(joint.anchorA) - np.array(joint.anchorB))))


def episodes(seeds=(1, 2, 3), hardcore=False):
    """(walker, state) after every step of one random episode per seed."""
    for seed in seeds:
        sim = WalkerSim(hardcore)
        rng = np.random.default_rng(seed)
        step = sim.reset(seed=seed)
        while True:
            yield sim.env.unwrapped, step.state
            if step.done:
                break
            step = sim.step(rng.uniform(-1, 1, 4).astype(np.float32))
        sim.close()


@pytest.fixture(scope="module")
def model() -> URDF:
    return URDF.from_xml_string(robot_model.urdf())


@pytest.fixture(scope="module")
def walker():
    sim = WalkerSim()
    sim.reset(seed=0)
    yield sim.env.unwrapped
    sim.close()


def test_urdf_has_the_env_joints_limits_and_links(model, walker):
    assert model.get_root() == contract.HULL_FRAME
    links = {contract.HULL_FRAME}
    for leg in robot_model.LEGS:
        links.update(leg)
    assert {link.name for link in model.links} == links
    revolute = [j for j in model.joints if j.type == "revolute"]
    assert [j.name for j in revolute] == list(contract.JOINT_NAMES)
    for joint, env_joint, speed in zip(revolute, walker.joints, (4, 6, 4, 6)):
        assert joint.limit.lower == pytest.approx(env_joint.lowerLimit)
        assert joint.limit.upper == pytest.approx(env_joint.upperLimit)
        assert joint.limit.effort == 80 and joint.limit.velocity == speed
        assert joint.axis == [0.0, -1.0, 0.0]
        # The reference angle Box2D measures the joint from is the origin's pitch.
        assert -joint.origin.rpy[1] == pytest.approx(env_joint.GetReferenceAngle())
        # The joint's anchor in its parent body, from the parent link's origin (a thigh's is
        # at its hip, the hip joint's anchor on it).
        parent = env_joint.bodyA
        anchor = np.array(parent.GetLocalPoint(env_joint.anchorA))
        if parent != walker.hull:
            hip = walker.joints[walker.joints.index(env_joint) - 1]
            anchor -= np.array(parent.GetLocalPoint(hip.anchorB))
        x, _, z = joint.origin.xyz
        assert (x, z) == pytest.approx(tuple(anchor), abs=1e-6)
    chains = {(j.parent, j.child) for j in model.joints}
    for thigh, shin, foot in robot_model.LEGS:
        assert {(contract.HULL_FRAME, thigh), (thigh, shin), (shin, foot)} <= chains


def test_urdf_boxes_are_the_env_bodies(model, walker):
    """Each leg link's box is its Box2D polygon; the hull's boxes stay inside its polygon."""
    links = {link.name: link for link in model.links}
    for (thigh, shin, _), upper, lower in zip(
        robot_model.LEGS, walker.legs[::2], walker.legs[1::2]
    ):
        for name, body in ((thigh, upper), (shin, lower)):
            (visual,) = links[name].visuals
            xs, ys = zip(*body.fixtures[0].shape.vertices)
            width, _, height = visual.geometry.size
            assert (width, height) == pytest.approx((max(xs) - min(xs), max(ys) - min(ys)))
    polygon = walker.hull.fixtures[0].shape.vertices
    hull_xs, hull_ys = zip(*polygon)
    area = 0.0
    for visual in links[contract.HULL_FRAME].visuals:
        (x, _, z), (sx, _, sz) = visual.origin.xyz, visual.geometry.size
        assert min(hull_xs) - 1e-6 <= x - sx / 2 and x + sx / 2 <= max(hull_xs) + 1e-6
        assert min(hull_ys) - 1e-6 <= z - sz / 2 and z + sz / 2 <= max(hull_ys) + 1e-6
        area += sx * sz
    hull_area = (
        0.5
        * abs(  # the shoelace formula
            sum(
                x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(polygon, [*polygon[1:], polygon[0]])
            )
        )
    )
    assert 0.85 * hull_area < area < hull_area


def test_urdf_joints_give_the_same_transforms(model):
    """robot_state_publisher, fed this URDF and joint_states, computes the sim's own /tf."""
    joints = {j.child: j for j in model.joints}
    for _, state in episodes(seeds=(4,)):
        for tf in robot_model.transforms(state):
            if tf.parent == contract.WORLD_FRAME or tf.child == contract.LIDAR_FRAME:
                continue
            joint = joints[tf.child]
            expected = rpy_rotation(*joint.origin.rpy)
            if joint.type == "revolute":
                angle = state.joint_angles[contract.JOINT_NAMES.index(joint.name)]
                expected = expected @ axis_rotation(joint.axis, angle)
            np.testing.assert_allclose(rotation(tf.rotation), expected, atol=1e-12)
            np.testing.assert_allclose(tf.translation, joint.origin.xyz, atol=1e-12)


@pytest.mark.slow
def test_tf_tree_follows_the_box2d_bodies_over_whole_episodes():
    """Base and link angles exactly; positions as far as Box2D's joints hold (its solver lets
    a joint's anchors drift apart, by up to decimetres right after a reset)."""
    steps = 0
    for walker, state in episodes():
        poses = world_poses(robot_model.transforms(state, camera=True))
        rot, pos = poses[contract.HULL_FRAME]
        np.testing.assert_allclose(pos, box2d(*walker.hull.position), atol=1e-12)
        np.testing.assert_allclose(rot, axis_rotation((0, -1, 0), walker.hull.angle), atol=1e-12)
        for leg, (thigh, shin, foot) in enumerate(robot_model.LEGS):
            upper, lower = walker.legs[2 * leg], walker.legs[2 * leg + 1]
            hip, knee = walker.joints[2 * leg], walker.joints[2 * leg + 1]
            drift = separation(hip)
            for link, body, joint in ((thigh, upper, hip), (shin, lower, knee)):
                rot, pos = poses[link]
                np.testing.assert_allclose(rot, axis_rotation((0, -1, 0), body.angle), atol=1e-6)
                centre = pos + rot @ np.array([0.0, 0.0, -LEG_H / 2])
                error = np.linalg.norm((centre - box2d(*body.position))[[0, 2]])
                assert error <= drift + 1e-5, (link, steps)
                drift += separation(knee) if joint is hip else 0.0
            sole = lower.transform * (0.0, min(v[1] for v in lower.fixtures[0].shape.vertices))
            error = np.linalg.norm((poses[foot][1] - box2d(*sole))[[0, 2]])
            assert error <= separation(hip) + separation(knee) + 1e-5
            assert poses[foot][1][1] == pytest.approx(robot_model.LEG_Y[leg])
        # lidar_link: at the hull, gravity-aligned (x forward, y up), whatever the hull's pitch.
        rot, pos = poses[contract.LIDAR_FRAME]
        np.testing.assert_allclose(pos, box2d(*walker.hull.position), atol=1e-12)
        np.testing.assert_allclose(rot, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
        # camera: the middle of what env.render() shows, looking along +y, image y down.
        rot, pos = poses[contract.CAMERA_FRAME]
        width = contract.VIEWPORT_W / contract.SCALE
        assert pos[0] == pytest.approx(max(0.0, walker.scroll) + width / 2)
        np.testing.assert_allclose(rot, [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-12)
        steps += 1
    assert steps > 100


def test_lidar_rays_end_where_the_scan_says_in_lidar_link():
    """A LaserScan in lidar_link, placed by the TF tree, hits where Box2D's rays hit."""
    for walker, state in episodes(seeds=(5,)):
        rot, pos = world_poses(robot_model.transforms(state))[contract.LIDAR_FRAME]
        for i, ray in enumerate(walker.lidar):
            angle = contract.LIDAR_ANGLE_MIN + i * contract.LIDAR_ANGLE_INCREMENT
            r = ray.fraction * contract.LIDAR_RANGE
            hit = pos + rot @ np.array([r * math.cos(angle), r * math.sin(angle), 0.0])
            # p2: where the ray hit, or its end when it hit nothing (fraction 1)
            np.testing.assert_allclose(hit, box2d(*ray.p2), atol=1e-5)


@pytest.mark.slow
def test_markers_are_drawn_where_the_tf_tree_puts_the_bodies():
    """The hull marker is the hull polygon in base_link; each leg marker sits around its link
    and on the same side (y); the contact spheres at the feet."""
    for walker, state in episodes(seeds=(6,), hardcore=True):
        poses = world_poses(robot_model.transforms(state))
        markers = {(m.ns, m.id): m for m in visualization.robot_markers(walker, contract.stamp(1))}
        rot, pos = poses[contract.HULL_FRAME]
        hull = np.array([[p.x, p.y, p.z] for p in markers[visualization.HULL_NS, 0].points])
        local = (hull - pos) @ rot  # into base_link
        polygon = walker.hull.fixtures[0].shape.vertices
        for x, y, z in local:
            assert y == pytest.approx(0.0)
            assert min(np.hypot(x - vx, z - vy) for vx, vy in polygon) < 1e-5
        for leg, (thigh, shin, foot) in enumerate(robot_model.LEGS):
            hip, knee = walker.joints[2 * leg], walker.joints[2 * leg + 1]
            drift = separation(hip) + separation(knee)
            for i, link in ((2 * leg, thigh), (2 * leg + 1, shin)):
                points = np.array(
                    [[p.x, p.y, p.z] for p in markers[visualization.LEGS_NS, i].points]
                )
                rot, pos = poses[link]
                centre = pos + rot @ np.array([0.0, 0.0, -LEG_H / 2])
                assert np.linalg.norm(points.mean(axis=0)[[0, 2]] - centre[[0, 2]]) <= drift + 1e-5
                assert points[:, 1] == pytest.approx(robot_model.LEG_Y[leg])
            sphere = markers[visualization.CONTACTS_NS, leg].pose.position
            error = np.linalg.norm(np.array([sphere.x, sphere.y, sphere.z]) - poses[foot][1])
            assert error <= drift + 1e-5


def test_without_joint_tf_only_what_no_urdf_joint_gives():
    state = next(episodes(seeds=(1,)))[1]
    edges = [(tf.parent, tf.child) for tf in robot_model.transforms(state, joints=False)]
    assert edges == [
        (contract.WORLD_FRAME, contract.HULL_FRAME),
        (contract.HULL_FRAME, contract.LIDAR_FRAME),
    ]
    for joints in (True, False):
        for camera in (True, False):
            tfs = robot_model.transforms(state, joints, camera)
            assert [(tf.parent, tf.child) for tf in tfs] == list(robot_model.frames(joints, camera))
