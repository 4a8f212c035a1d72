"""The README's picture: the URDF and /tf drawn over the scan (walker_ros/robot/tf_drawing.py)."""

import math

from PIL import Image

from walker_ros import contract
from walker_ros.deployment.policies import load_act
from walker_ros.robot import robot_model, tf_drawing


def test_the_scan_placed_by_tf_ends_where_box2d_hit():
    sim, state = tf_drawing.walk(60, load_act("td3", "nominal"))
    try:
        scan = contract.to_messages(state, contract.stamp(61)).scan
        poses = tf_drawing.frame_poses(robot_model.transforms(state))
        origin, ends = tf_drawing.scan_rays(scan, poses)
        hull_x, hull_z = state.hull_position
        assert math.dist(origin, (hull_x, hull_z)) < 1e-9
        hits = 0
        for ((x, z), hit), ray in zip(ends, sim.env.unwrapped.lidar, strict=True):
            if hit:
                hits += 1
                assert math.dist((x, z), tuple(ray.p2)) < 1e-4
        assert hits >= 5
    finally:
        sim.close()


def test_urdf_boxes_sit_on_their_links():
    boxes = tf_drawing.urdf_boxes(robot_model.urdf())
    links = {link for link, _, _, _ in boxes}
    assert links == {contract.HULL_FRAME, *contract.THIGH_FRAMES, *contract.SHIN_FRAMES}
    assert set(tf_drawing.materials(robot_model.urdf())) == {"hull", "leg_1", "leg_2"}


def test_the_screenshot_is_drawn(tmp_path):
    out = tf_drawing.screenshot(tmp_path / "tf_scan.png", load_act("td3", "nominal"), steps=5)
    with Image.open(out) as image:
        assert image.size == (960, 504)
