"""The walker as RViz or Foxglove draw it, in matplotlib: the URDF's boxes placed by the TF
tree, every frame's axes, and the LaserScan rays, side on (odom's x-z plane).

Everything drawn comes from what the sim publishes for a step: `robot_model.urdf()` (the
`robot_description` string), `robot_model.transforms` (the `/tf` tree) and `contract.to_messages`
(the `scan`); the terrain is the env's, for context. `docs/make_screenshot.py` draws the
README's picture with it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple
from xml.etree import ElementTree

import numpy as np
from sensor_msgs.msg import LaserScan

from walker_ros import contract
from walker_ros.contract import Act
from walker_ros.robot import robot_model
from walker_ros.robot.robot_model import Transform
from walker_ros.robot.walker_env import RobotState, WalkerSim

if TYPE_CHECKING:
    from matplotlib.axes import Axes

# The env's terrain_poly: (polygon [(x, y) m], RGB 0..255) pairs.
Terrain = Sequence[tuple[Sequence[tuple[float, float]], tuple[int, int, int]]]

AXIS_LENGTH = 0.25  # m, a frame's drawn x and z axes
_CORNERS = ((-1, -1), (1, -1), (1, 1), (-1, 1))  # a box's, in half sizes


class Pose(NamedTuple):
    """A frame's pose in odom: translation (x, y, z) and rotation (x, y, z, w)."""

    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]

    def apply(self, point: tuple[float, float, float]) -> tuple[float, float, float]:
        """`point` in this frame, in odom."""
        x, y, z = rotate(self.rotation, point)
        tx, ty, tz = self.translation
        return (tx + x, ty + y, tz + z)


def rotate(q: tuple[float, ...], v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Vector `v` turned by quaternion `q` (x, y, z, w): q * v * q^-1."""
    conjugate = (-q[0], -q[1], -q[2], q[3])
    x, y, z, _ = robot_model.multiply(robot_model.multiply(q, (*v, 0.0)), conjugate)
    return (x, y, z)


def frame_poses(transforms: list[Transform]) -> dict[str, Pose]:
    """Every frame's pose in odom, chaining the TF tree from its root."""
    poses = {contract.WORLD_FRAME: Pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))}
    pending = list(transforms)
    while pending:
        ready = [t for t in pending if t.parent in poses]
        if not ready:
            raise ValueError(f"frames not connected to {contract.WORLD_FRAME}: {pending}")
        for t in ready:
            parent = poses[t.parent]
            poses[t.child] = Pose(
                parent.apply(t.translation), robot_model.multiply(parent.rotation, t.rotation)
            )
            pending.remove(t)
    return poses


def urdf_boxes(urdf: str) -> list[tuple[str, tuple[float, ...], tuple[float, ...], str]]:
    """(link, origin xyz, size xyz, material) of every box visual in `urdf`."""
    boxes = []
    for link in ElementTree.fromstring(urdf).iter("link"):
        for visual in link.iter("visual"):
            xyz = tuple(float(v) for v in visual.find("origin").get("xyz").split())
            size = tuple(float(v) for v in visual.find("geometry/box").get("size").split())
            boxes.append((link.get("name"), xyz, size, visual.find("material").get("name")))
    return boxes


def materials(urdf: str) -> dict[str, tuple[float, float, float]]:
    """Material name -> RGB (0..1) from `urdf`."""
    out = {}
    for material in ElementTree.fromstring(urdf).iter("material"):
        color = material.find("color")
        if color is not None:
            r, g, b, _ = (float(v) for v in color.get("rgba").split())
            out[material.get("name")] = (r, g, b)
    return out


def scan_rays(
    scan: LaserScan, poses: dict[str, Pose]
) -> tuple[tuple[float, float], list[tuple[tuple[float, float], bool]]]:
    """The scan's origin and each ray's end in odom (x, z), and whether the ray hit: a hit
    ends at its range, a miss (+inf) at range_max."""
    lidar = poses[scan.header.frame_id]
    x0, _, z0 = lidar.apply((0.0, 0.0, 0.0))
    ends = []
    for i, r in enumerate(scan.ranges):
        angle = scan.angle_min + i * scan.angle_increment
        reach = r if math.isfinite(r) else scan.range_max
        x, _, z = lidar.apply((reach * math.cos(angle), reach * math.sin(angle), 0.0))
        ends.append(((x, z), math.isfinite(r)))
    return (x0, z0), ends


def draw(
    ax: Axes, urdf: str, transforms: list[Transform], scan: LaserScan, terrain: Terrain = ()
) -> None:
    """URDF boxes placed by `transforms`, frame axes with names, the `scan` (a LaserScan) as
    rays to its hits, on a matplotlib Axes, in odom's x (right) and z (up)."""
    poses = frame_poses(transforms)
    for polygon, color in terrain:
        xs, zs = zip(*polygon)
        ax.fill(xs, zs, color=np.array(color) / 255, zorder=0)
    origin, ends = scan_rays(scan, poses)
    for (x, z), hit in ends:
        style = "-" if hit else ":"
        ax.plot([origin[0], x], [origin[1], z], style, color="red", lw=1, zorder=2)
        if hit:
            ax.plot(x, z, "o", color="red", ms=4, zorder=3)
    colors = materials(urdf)
    # Leg 2 is nearer the env's camera (y < 0): drawn last, as the env draws it.
    for link, (x, y, z), size, material in sorted(
        urdf_boxes(urdf), key=lambda box: -poses[box[0]].translation[1]
    ):
        hx, hz = size[0] / 2, size[2] / 2
        corners = [poses[link].apply((x + dx * hx, y, z + dz * hz)) for dx, dz in _CORNERS]
        ax.fill(
            [c[0] for c in corners],
            [c[2] for c in corners],
            color=colors[material],
            alpha=0.85,
            ec="black",
            lw=0.5,
            zorder=4,
        )
    for name, pose in poses.items():
        o = pose.apply((0.0, 0.0, 0.0))
        for axis, color in (((AXIS_LENGTH, 0.0, 0.0), "red"), ((0.0, 0.0, AXIS_LENGTH), "blue")):
            tip = pose.apply(axis)
            ax.plot([o[0], tip[0]], [o[2], tip[2]], color=color, lw=1.2, zorder=5)
        ax.annotate(name, (o[0], o[2]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.set_aspect("equal")
    ax.set_xlabel("odom x (m)")
    ax.set_ylabel("odom z (m)")


def walk(steps: int, act: Act, seed: int = 0) -> tuple[WalkerSim, RobotState]:
    """The walker after `steps` physics steps of `act`, from reset(seed)."""
    sim = WalkerSim()
    step = sim.reset(seed=seed)
    for _ in range(steps):
        step = sim.step(act(step.obs))
    return sim, step.state


def screenshot(path: Path, act: Act, steps: int = 120, seed: int = 0) -> Path:
    """Draw the walker of step `steps` of `act` (a TD3 walk, seed `seed`) with its scan into
    `path` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sim, state = walk(steps, act, seed)
    scan = contract.to_messages(state, contract.stamp(steps + 1)).scan
    x = state.hull_position[0]
    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=120)
    draw(
        ax, robot_model.urdf(), robot_model.transforms(state), scan, sim.env.unwrapped.terrain_poly
    )
    ax.set_xlim(x - 2.0, x + 6.0)
    ax.set_ylim(state.hull_position[1] - 3.0, state.hull_position[1] + 1.2)
    ax.set_title(
        f"URDF and /tf over the scan, step {steps} of a TD3 walk (seed {seed})", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    sim.close()
    return path
