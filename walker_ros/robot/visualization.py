"""What RViz needs to see the walker: the scene as a MarkerArray and the env's frame as an Image.

Message building only (no node code): the sim node calls these when `markers_every` or
`camera_every` is set. Axes follow the contract (REP 103): Box2D x -> x, Box2D y -> z, so the
scene lies in the x-z plane of `contract.WORLD_FRAME`. The sim is planar; the small y offsets of
the legs (`LEG_Y`, the URDF's) only keep RViz from drawing two overlapping parts in one plane.

Every part keeps one marker id in the namespace of its kind, so a new message replaces the old
markers in place:

| namespace | ids | marker |
|---|---|---|
| `terrain` | 0 ground, 1 surface, 2 obstacles (hardcore) | triangle list, line strip, triangles |
| `hull` | 0 | triangle list |
| `legs` | 0 upper_1, 1 lower_1, 2 upper_2, 3 lower_2 | triangle lists |
| `lidar` | 0..9, one per ray | line strip from the hull to the hit (faint: no hit) |
| `contacts` | 0 leg_1, 1 leg_2 | sphere at the foot: green touching, grey not |

The terrain changes only at a reset: it goes out with lifetime 0 (kept until replaced), the
moving parts with a lifetime of a few publish periods, so they vanish when a sim or a replay
stops instead of freezing in place.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point
from sensor_msgs.msg import Image
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from walker_ros import contract
from walker_ros.robot import robot_model

TERRAIN_NS, HULL_NS, LEGS_NS, LIDAR_NS, CONTACTS_NS = (
    "terrain",
    "hull",
    "legs",
    "lidar",
    "contacts",
)
GROUND_ID, SURFACE_ID, OBSTACLES_ID = 0, 1, 2
LEG_Y = tuple(y for y in robot_model.LEG_Y for _ in range(2))  # m, legs[0..3], as the URDF
LINE_WIDTH = 0.03  # m
FOOT_DIAMETER = 0.15  # m
MIN_LIFETIME = 0.5  # s
TERRAIN_EVERY = 500  # physics steps between terrain repeats (10 s of sim time), for late viewers

# The env's own colours (gymnasium/envs/box2d/bipedal_walker.py), as 0..255 RGB.
GROUND_RGB = (102, 153, 76)
SURFACE_RGB = (76, 230, 76)
OBSTACLE_RGB = (230, 230, 230)
LIDAR_RGB = (255, 0, 0)
TOUCH_RGB = (40, 220, 40)
NO_TOUCH_RGB = (128, 128, 128)


def lifetime_for(every: int) -> float:
    """Seconds a moving part stays without an update: five publish periods, at least 0.5 s."""
    return max(MIN_LIFETIME, 5 * every / contract.FPS)


def scene_markers(
    env, stamp: Time, terrain: bool = True, robot: bool = True, lifetime_s: float = 1.0
) -> MarkerArray:
    """The scene of `env` (a BipedalWalker, wrapped or not, after a reset) at `stamp`.

    `terrain=False` leaves the terrain out: it changes only at a reset, so it need not go out
    with every step.
    """
    walker = getattr(env, "unwrapped", env)
    if getattr(walker, "hull", None) is None:
        raise ValueError("the env has no scene yet: reset it first")
    markers = []
    if terrain:
        markers += terrain_markers(walker, stamp)
    if robot:
        markers += robot_markers(walker, stamp, lifetime_s)
    return MarkerArray(markers=markers)


def terrain_markers(walker, stamp: Time) -> list[Marker]:
    """Ground (filled), its surface line, and the hardcore obstacles (or a DELETE if none)."""
    ground = _marker(TERRAIN_NS, GROUND_ID, Marker.TRIANGLE_LIST, stamp, GROUND_RGB, 0.0)
    surface = _marker(TERRAIN_NS, SURFACE_ID, Marker.LINE_STRIP, stamp, SURFACE_RGB, 0.0)
    surface.scale.x = LINE_WIDTH
    for i, (poly, _color) in enumerate(walker.terrain_poly):
        # (x0, y0), (x1, y1), (x1, 0), (x0, 0): the strip under one terrain segment.
        ground.points += _fan([_point(x, y) for x, y in poly])
        if i == 0:
            surface.points.append(_point(*poly[0]))
        surface.points.append(_point(*poly[1]))

    obstacles = _marker(TERRAIN_NS, OBSTACLES_ID, Marker.TRIANGLE_LIST, stamp, OBSTACLE_RGB, 0.0)
    for body in walker.terrain:
        for fixture in body.fixtures:
            vertices = fixture.shape.vertices
            if len(vertices) > 2:  # a polygon (stump, stair, pit wall), not a ground edge
                transform = body.transform
                obstacles.points += _fan([_point(*(transform * v)) for v in vertices])
    if not obstacles.points:
        obstacles.action = Marker.DELETE  # clears a previous hardcore episode's obstacles
    return [ground, surface, obstacles]


def robot_markers(walker, stamp: Time, lifetime_s: float = 1.0) -> list[Marker]:
    """Hull, the four leg segments, the ten lidar rays and the two foot contacts."""
    hull = _body_marker(walker.hull, HULL_NS, 0, stamp, walker.hull.color1, 0.0, lifetime_s)
    markers = [hull]
    for i, leg in enumerate(walker.legs):
        markers.append(_body_marker(leg, LEGS_NS, i, stamp, leg.color1, LEG_Y[i], lifetime_s))
    for i, ray in enumerate(walker.lidar):
        hit = ray.fraction < 1.0
        line = _marker(
            LIDAR_NS, i, Marker.LINE_STRIP, stamp, LIDAR_RGB, lifetime_s, 1.0 if hit else 0.25
        )
        line.scale.x = LINE_WIDTH / 2
        line.points = [_point(*ray.p1), _point(*ray.p2)]
        markers.append(line)
    for i, lower in enumerate((walker.legs[1], walker.legs[3])):
        touching = bool(lower.ground_contact)
        rgb, alpha = (TOUCH_RGB, 1.0) if touching else (NO_TOUCH_RGB, 0.4)
        sphere = _marker(CONTACTS_NS, i, Marker.SPHERE, stamp, rgb, lifetime_s, alpha)
        sphere.scale.x = sphere.scale.y = sphere.scale.z = FOOT_DIAMETER
        vertices = lower.fixtures[0].shape.vertices
        foot = lower.transform * (0.0, min(v[1] for v in vertices))  # middle of the sole
        sphere.pose.position = _point(foot[0], foot[1], LEG_Y[2 * i + 1])
        markers.append(sphere)
    return markers


def render_image(env_frame: np.ndarray, stamp: Time, frame_id: str = contract.CAMERA_FRAME):
    """A sensor_msgs/Image (rgb8) of one `env.render()` frame (height x width x 3, uint8)."""
    frame = np.asarray(env_frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"expected an HxWx3 uint8 frame, got {frame.shape} {frame.dtype}")
    height, width = frame.shape[:2]
    msg = Image(height=height, width=width, encoding="rgb8", is_bigendian=0, step=width * 3)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.data = np.ascontiguousarray(frame).tobytes()
    return msg


def _marker(ns, marker_id, kind, stamp, rgb, lifetime_s, alpha=1.0) -> Marker:
    marker = Marker(ns=ns, id=marker_id, type=kind, action=Marker.ADD)
    marker.header.frame_id = contract.WORLD_FRAME
    marker.header.stamp = stamp
    marker.scale.x = marker.scale.y = marker.scale.z = 1.0
    marker.color = ColorRGBA(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=float(alpha))
    marker.lifetime = _duration(lifetime_s)
    return marker


def _body_marker(body, ns, marker_id, stamp, rgb, y, lifetime_s) -> Marker:
    """A Box2D body's polygon fixtures as triangles in world coordinates."""
    marker = _marker(ns, marker_id, Marker.TRIANGLE_LIST, stamp, rgb, lifetime_s)
    transform = body.transform
    for fixture in body.fixtures:
        marker.points += _fan([_point(*(transform * v), y) for v in fixture.shape.vertices])
    return marker


def _fan(points: list[Point]) -> list[Point]:
    """Triangles of a convex polygon (every Box2D polygon is convex)."""
    out = []
    for a, b in pairwise(points[1:]):
        out += [points[0], a, b]
    return out


def _point(x, y, depth: float = 0.0) -> Point:
    """Box2D (x, y) -> REP 103 (x, depth, z)."""
    return Point(x=float(x), y=float(depth), z=float(y))


def _duration(seconds: float) -> Duration:
    nanoseconds = round(seconds * 1e9)
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)
