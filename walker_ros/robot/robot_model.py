"""The walker as a robot model: its URDF and its transforms, from the env's own dimensions.

No messages here: the URDF is a string, a transform a tuple; the sim node publishes them (as
CDR, `walker_ros.cdr.TfEncoder`). Frames and joints are the contract's; axes follow REP 103 as
the contract does: Box2D (x, y) -> (x, z), and a counter-clockwise Box2D angle turns about -y,
so every joint's axis is -y and a joint's angle is the env's `joint.angle` unchanged.

The tree: `odom -> base_link` (the hull), `base_link -> leg_N_thigh` (hip_N, at the hip anchor),
`leg_N_thigh -> leg_N_shin` (knee_N, at the knee), `leg_N_shin -> leg_N_foot` (fixed, the middle
of the sole), `base_link -> lidar_link` (at the hull, turned back to gravity-aligned, so not a
URDF joint) and `odom -> camera` (the env's side view, when it renders). The feet never move
on their shins: the sim latches them on `/tf_static` once, the rest goes on `/tf` every step.
"""

from __future__ import annotations

import math
from typing import NamedTuple
from xml.etree import ElementTree

from gymnasium.envs.box2d.bipedal_walker import (
    HULL_POLY,
    LEG_DOWN,
    LEG_H,
    LEG_W,
    MOTORS_TORQUE,
    SCALE,
    SPEED_HIP,
    SPEED_KNEE,
    VIEWPORT_H,
    VIEWPORT_W,
)

from walker_ros import contract
from walker_ros.robot.walker_env import RobotState

ROBOT_NAME = "bipedal_walker"
# The env sets these limits as literals in BipedalWalker.reset (tests read them off a live env).
HIP_LIMITS = (-0.8, 1.1)  # rad
KNEE_LIMITS = (-1.6, -0.1)  # rad
# Box2D measures a joint's angle from the pose it was made in: reset makes leg i (-1, +1) at
# i * 0.05 rad with the hull at 0, so a thigh stands at hip angle + this (the knees at + 0).
HIP_REFERENCE = (-0.05, 0.05)  # rad, hip_1, hip_2
SHIN_W = 0.8 * LEG_W  # LOWER_FD's box is 0.8 of the thigh's width
# The sim is planar; the legs sit this far either side of the hull (leg 1 left), so a viewer
# does not draw both in one plane. The markers use the same offsets.
LEG_Y = (0.15, -0.15)  # m
DEPTH = 0.1  # m, how thick the model is drawn along y
CAMERA_DISTANCE = 10.0  # m behind the x-z plane, on the -y side (the env's view: leg 2 in front)
# The env's colours (RGB 0..255): hull color1, and each leg's color1 (i = -1, +1 in reset).
HULL_RGB = (127, 51, 229)
LEG_RGB = ((178, 101, 152), (128, 51, 102))

_HALF = math.sqrt(0.5)
_LIDAR_IN_ODOM = (_HALF, 0.0, 0.0, _HALF)  # +90 deg about x: x forward, y up, z = -y of odom
_CAMERA_IN_ODOM = (-_HALF, 0.0, 0.0, _HALF)  # -90 deg about x: optical z = +y, image y down
_IDENTITY = (0.0, 0.0, 0.0, 1.0)
# Each leg's links: (thigh, shin, foot).
LEGS = tuple(zip(contract.THIGH_FRAMES, contract.SHIN_FRAMES, contract.FOOT_FRAMES))


class Transform(NamedTuple):
    """One edge of the TF tree: `child`'s pose in `parent`, rotation as (x, y, z, w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def pitch(angle: float) -> tuple[float, float, float, float]:
    """The quaternion of a counter-clockwise Box2D angle: a turn of -angle about y."""
    return (0.0, -math.sin(angle / 2), 0.0, math.cos(angle / 2))


def multiply(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    """Quaternion product a * b (b first, then a), both (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def frames(
    joints: bool = True, camera: bool = False, fixed: bool = True
) -> tuple[tuple[str, str], ...]:
    """(parent, child) of what `transforms` returns, in its order."""
    edges = [(contract.WORLD_FRAME, contract.HULL_FRAME)]
    if joints:
        for thigh, shin, foot in LEGS:
            edges += [(contract.HULL_FRAME, thigh), (thigh, shin)]
            edges += [(shin, foot)] if fixed else []
    edges.append((contract.HULL_FRAME, contract.LIDAR_FRAME))
    if camera:
        edges.append((contract.WORLD_FRAME, contract.CAMERA_FRAME))
    return tuple(edges)


def fixed_transforms() -> list[Transform]:
    """The edges that never move (`/tf_static`): each foot, the middle of its sole."""
    return [Transform(shin, foot, (0.0, 0.0, -LEG_H), _IDENTITY) for _, shin, foot in LEGS]


def transforms(
    state: RobotState, joints: bool = True, camera: bool = False, fixed: bool = True
) -> list[Transform]:
    """The TF tree of one physics step. `joints=False` leaves out the leg links, which
    robot_state_publisher computes from the URDF and joint_states; `fixed=False` the edges
    of `fixed_transforms` (what `/tf` carries)."""
    x, y = state.hull_position
    hull = pitch(state.hull_angle)
    out = [Transform(contract.WORLD_FRAME, contract.HULL_FRAME, (x, 0.0, y), hull)]
    if joints:
        for leg, (thigh, shin, _) in enumerate(LEGS):
            hip, knee = state.joint_angles[2 * leg], state.joint_angles[2 * leg + 1]
            out += [
                Transform(
                    contract.HULL_FRAME,
                    thigh,
                    (0.0, LEG_Y[leg], LEG_DOWN),
                    pitch(hip + HIP_REFERENCE[leg]),
                ),
                Transform(thigh, shin, (0.0, 0.0, -LEG_H), pitch(knee)),
            ]
            out += [fixed_transforms()[leg]] if fixed else []
    lidar = multiply(pitch(-state.hull_angle), _LIDAR_IN_ODOM)  # undo the hull's pitch
    out.append(Transform(contract.HULL_FRAME, contract.LIDAR_FRAME, (0.0, 0.0, 0.0), lidar))
    if camera:
        out.append(
            Transform(
                contract.WORLD_FRAME, contract.CAMERA_FRAME, camera_position(x), _CAMERA_IN_ODOM
            )
        )
    return out


def camera_position(hull_x: float) -> tuple[float, float, float]:
    """The middle of the env's rendered view: it scrolls to keep the hull a fifth in from the
    left (BipedalWalker.step's `scroll`, never below 0), the full viewport high."""
    width, height = VIEWPORT_W / SCALE, VIEWPORT_H / SCALE
    left = max(0.0, hull_x - width / 5)
    return (left + width / 2, -CAMERA_DISTANCE, height / 2)


def urdf() -> str:
    """The walker's URDF: the hull, two thighs and two shins as boxes, four revolute joints
    named as in joint_states with the env's limits, torque and motor speeds, and the feet."""
    robot = ElementTree.Element("robot", name=ROBOT_NAME)
    for name, rgb in [("hull", HULL_RGB), ("leg_1", LEG_RGB[0]), ("leg_2", LEG_RGB[1])]:
        material = ElementTree.SubElement(robot, "material", name=name)
        ElementTree.SubElement(material, "color", rgba=" ".join(_num(c / 255) for c in rgb) + " 1")

    hull = ElementTree.SubElement(robot, "link", name=contract.HULL_FRAME)
    for (x0, z0), (x1, z1) in _hull_boxes():
        _box(hull, ((x0 + x1) / 2, 0.0, (z0 + z1) / 2), (x1 - x0, DEPTH, z1 - z0), "hull")
    for leg, (thigh, shin, foot) in enumerate(LEGS):
        material = f"leg_{leg + 1}"
        for link, width in [(thigh, LEG_W), (shin, SHIN_W)]:
            element = ElementTree.SubElement(robot, "link", name=link)
            _box(element, (0.0, 0.0, -LEG_H / 2), (width, DEPTH, LEG_H), material)
        ElementTree.SubElement(robot, "link", name=foot)
        hip, knee = contract.JOINT_NAMES[2 * leg], contract.JOINT_NAMES[2 * leg + 1]
        hip_origin = (0.0, LEG_Y[leg], LEG_DOWN)
        hip_joint = _joint(robot, hip, "revolute", contract.HULL_FRAME, thigh, hip_origin)
        hip_joint.find("origin").set("rpy", f"0 {_num(-HIP_REFERENCE[leg])} 0")  # pitch(ref)
        _limit(hip_joint, HIP_LIMITS, SPEED_HIP)
        knee_joint = _joint(robot, knee, "revolute", thigh, shin, (0.0, 0.0, -LEG_H))
        _limit(knee_joint, KNEE_LIMITS, SPEED_KNEE)
        _joint(robot, f"{foot}_joint", "fixed", shin, foot, (0.0, 0.0, -LEG_H))
    ElementTree.indent(robot)
    return '<?xml version="1.0"?>\n' + ElementTree.tostring(robot, encoding="unicode") + "\n"


def _hull_boxes() -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The hull polygon as boxes ((x0, z0), (x1, z1)) in m: the part below its lower right
    corner's height, and the part above it back to the upper edge's front end. URDF has no
    polygon, so the sloping nose above (a ninth of the area) is left out."""
    xs, ys = [x for x, _ in HULL_POLY], [y for _, y in HULL_POLY]
    front_top = max(p for p in HULL_POLY if p[0] == max(xs))[1]  # (+34, +1): where the slope ends
    nose = max(x for x, y in HULL_POLY if y == max(ys))  # (+6, +9): where it starts
    boxes = [((min(xs), min(ys)), (max(xs), front_top)), ((min(xs), front_top), (nose, max(ys)))]
    return [((x0 / SCALE, z0 / SCALE), (x1 / SCALE, z1 / SCALE)) for (x0, z0), (x1, z1) in boxes]


def _box(link, xyz, size, material: str) -> None:
    visual = ElementTree.SubElement(link, "visual")
    ElementTree.SubElement(visual, "origin", xyz=_xyz(xyz), rpy="0 0 0")
    geometry = ElementTree.SubElement(visual, "geometry")
    ElementTree.SubElement(geometry, "box", size=_xyz(size))
    ElementTree.SubElement(visual, "material", name=material)


def _joint(robot, name: str, kind: str, parent: str, child: str, xyz) -> ElementTree.Element:
    joint = ElementTree.SubElement(robot, "joint", name=name, type=kind)
    ElementTree.SubElement(joint, "parent", link=parent)
    ElementTree.SubElement(joint, "child", link=child)
    ElementTree.SubElement(joint, "origin", xyz=_xyz(xyz), rpy="0 0 0")
    return joint


def _limit(joint: ElementTree.Element, limits: tuple[float, float], speed: float) -> None:
    """A revolute joint's axis (-y: the env's counter-clockwise) and the env's limits."""
    ElementTree.SubElement(joint, "axis", xyz="0 -1 0")
    ElementTree.SubElement(
        joint,
        "limit",
        lower=_num(limits[0]),
        upper=_num(limits[1]),
        effort=_num(MOTORS_TORQUE),
        velocity=_num(speed),
    )


def _xyz(values) -> str:
    return " ".join(_num(v) for v in values)


def _num(value: float) -> str:
    return repr(float(value))
