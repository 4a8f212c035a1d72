"""Seeing the walker: scene markers, camera images, episode GIFs, learning-curve plots."""

import csv
import math
import re

import numpy as np
import pytest
from PIL import Image as PilImage
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image
from visualization_msgs.msg import Marker, MarkerArray

from walker_ros import cli, contract
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.sim import SimNode
from walker_ros.nodes.spin import StartupError
from walker_ros.robot import render, visualization
from walker_ros.robot.walker_env import make_env
from walker_ros.testing import next_domain_id

EXPECTED_IDS = {
    "terrain": {0, 1, 2},
    "hull": {0},
    "legs": {0, 1, 2, 3},
    "lidar": set(range(10)),
    "contacts": {0, 1},
}


@pytest.fixture
def walked_env():
    """A hardcore env (it has obstacles) some random steps into an episode."""
    env = make_env(hardcore=True)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step(rng.uniform(-1, 1, 4).astype(np.float32))
    yield env
    env.close()


def ids_by_namespace(markers: MarkerArray) -> dict[str, list[int]]:
    ids: dict[str, list[int]] = {}
    for m in markers.markers:
        ids.setdefault(m.ns, []).append(m.id)
    return ids


def test_markers_are_well_formed(walked_env):
    t = contract.stamp(1234)
    markers = visualization.scene_markers(walked_env, t, lifetime_s=0.5)
    ids = ids_by_namespace(markers)
    assert {ns: set(v) for ns, v in ids.items()} == EXPECTED_IDS
    assert all(len(v) == len(set(v)) for v in ids.values())  # one id per part
    for m in markers.markers:
        assert m.header.frame_id == contract.WORLD_FRAME
        assert m.header.stamp == t
        assert m.action == Marker.ADD  # hardcore seed 4 has obstacles
        coords = [(p.x, p.y, p.z) for p in m.points] + [
            (m.pose.position.x, m.pose.position.y, m.pose.position.z)
        ]
        assert np.isfinite(coords).all()
        assert m.color.a > 0 and m.scale.x > 0
        if m.type == Marker.TRIANGLE_LIST:
            assert m.points and len(m.points) % 3 == 0
        if m.type == Marker.LINE_STRIP:
            assert len(m.points) >= 2
        lifetime = m.lifetime.sec + m.lifetime.nanosec * 1e-9
        assert lifetime == pytest.approx(0.0 if m.ns == "terrain" else 0.5)


def test_markers_follow_rep_103(walked_env):
    walker = walked_env.unwrapped
    scene = visualization.scene_markers(walked_env, contract.stamp(1))
    markers = {(m.ns, m.id): m for m in scene.markers}
    hull = np.array([(p.x, p.y, p.z) for p in markers["hull", 0].points])
    x, y = walker.hull.position
    assert hull[:, 0].min() < x < hull[:, 0].max()  # Box2D x -> x
    assert hull[:, 2].min() < y < hull[:, 2].max()  # Box2D y -> z
    assert np.all(hull[:, 1] == 0.0)
    ray = markers["lidar", 0].points
    assert (ray[0].x, ray[0].z) == pytest.approx(tuple(walker.lidar[0].p1))
    assert (ray[1].x, ray[1].z) == pytest.approx(tuple(walker.lidar[0].p2))
    for i, lower in enumerate((walker.legs[1], walker.legs[3])):
        green = markers["contacts", i].color.g > 0.8
        assert green == bool(lower.ground_contact)


def test_terrain_can_be_left_out_and_ids_stay_stable(walked_env):
    first = visualization.scene_markers(walked_env, contract.stamp(1))
    walked_env.step(np.zeros(4, dtype=np.float32))
    robot_only = visualization.scene_markers(walked_env, contract.stamp(2), terrain=False)
    assert "terrain" not in ids_by_namespace(robot_only)
    robot_keys = [(m.ns, m.id) for m in first.markers if m.ns != "terrain"]
    assert [(m.ns, m.id) for m in robot_only.markers] == robot_keys


def test_no_obstacles_deletes_the_obstacle_marker():
    env = make_env()
    env.reset(seed=0)
    scene = visualization.scene_markers(env, contract.stamp(0))
    markers = {(m.ns, m.id): m for m in scene.markers}
    env.close()
    assert markers["terrain", visualization.OBSTACLES_ID].action == Marker.DELETE
    assert markers["terrain", visualization.GROUND_ID].action == Marker.ADD


def test_an_env_without_a_scene_is_an_error():
    env = make_env()
    with pytest.raises(ValueError, match="reset"):
        visualization.scene_markers(env, contract.stamp(0))
    env.close()


def test_image_matches_the_env_frame():
    env = make_env(render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    env.close()
    assert frame.shape == (400, 600, 3)
    t = contract.stamp(7)
    msg = visualization.render_image(frame, t)
    assert (msg.height, msg.width, msg.step) == (400, 600, 600 * 3)
    assert msg.encoding == "rgb8" and msg.header.stamp == t
    assert msg.header.frame_id == contract.CAMERA_FRAME
    decoded = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(frame.shape)
    np.testing.assert_array_equal(decoded, frame)
    with pytest.raises(ValueError):
        visualization.render_image(np.zeros((4, 4), dtype=np.uint8), t)


def gif_frames(path) -> int:
    with PilImage.open(path) as gif:
        return gif.n_frames


@pytest.mark.parametrize("steps, every", [(25, 2), (9, 3)])
def test_gif_has_the_episode_frame_count(tmp_path, steps, every):
    actions = [np.zeros(4, dtype=np.float32)] * steps  # standing still: frames still differ
    out = tmp_path / "episode.gif"
    frames = render.render_episode(actions, seed=0, hardcore=False, out_path=out, every=every)
    assert frames == render.frame_count(steps, every) == 1 + math.ceil(steps / every)
    assert gif_frames(out) == frames
    with PilImage.open(out) as gif:
        assert gif.size == (300, 200)
        assert gif.info["duration"] == round(1000 * every / 50)


def test_render_policy_stops_at_the_episode_end(tmp_path):
    rng = np.random.default_rng(0)
    actions, _ = render.record_episode(lambda obs: rng.uniform(-1, 1, 4), seed=0)
    assert len(actions) < 300  # random actions fall soon: a short episode
    rng = np.random.default_rng(0)
    out = tmp_path / "policy.gif"
    frames = render.render_policy(lambda obs: rng.uniform(-1, 1, 4), seed=0, out_path=out)
    assert frames == render.frame_count(len(actions)) == gif_frames(out)
    # Extra actions after the end are not played.
    more = render.render_episode(actions + actions, 0, out_path=tmp_path / "more.gif")
    assert more == frames


class VisualListener(Node):
    def __init__(self, **kwargs):
        super().__init__("viewer", **kwargs)
        self.markers, self.images = [], []
        qos = contract.VISUAL_QOS
        self.create_subscription(MarkerArray, contract.MARKERS, self.markers.append, qos)
        self.create_subscription(Image, contract.CAMERA, self.images.append, qos)


def lockstep(**params):
    return [Parameter("mode", value="lockstep")] + [
        Parameter(k, value=v) for k, v in params.items()
    ]


def steps_of(msg) -> int:
    return contract.stamp_ns(msg.header.stamp) // 20_000_000


def test_sim_publishes_markers_and_camera_when_asked(ros):
    viewer = ros.add(VisualListener)
    ros.add(PolicyNode, "random_policy", policy_act("random"))
    sim = ros.add(SimNode, parameter_overrides=lockstep(markers_every=5, camera_every=10))

    def with_terrain():
        return [m for m in viewer.markers if m.markers[0].ns == "terrain"]

    # The first reset's markers go out before the viewer is matched; the next reset's arrive.
    assert ros.spin_until(lambda: with_terrain() and len(viewer.images) >= 2, 30)
    assert sim.count_publishers(contract.MARKERS) == 1
    assert len(viewer.markers) >= 4
    for msg in viewer.markers:
        stamps = {contract.stamp_ns(m.header.stamp) for m in msg.markers}
        assert len(stamps) == 1  # one stamp per array: the step's
        assert {ns: {m.id for m in msg.markers if m.ns == ns} for ns in EXPECTED_IDS} == {
            ns: ids if ns != "terrain" or msg in with_terrain() else set()
            for ns, ids in EXPECTED_IDS.items()
        }
        if steps_of(msg.markers[0]) % 5:
            assert msg in with_terrain()  # off the period only at a reset
    for image in viewer.images:
        assert (image.height, image.width, image.encoding) == (400, 600, "rgb8")
        assert len(image.data) == 400 * 600 * 3
        assert steps_of(image) % 10 == 0


def test_visuals_are_off_by_default(ros):
    sim = ros.add(SimNode, parameter_overrides=lockstep())
    assert not sim.visuals and not hasattr(sim.sim.env.unwrapped, "surf")  # never rendered
    assert sim.count_publishers(contract.MARKERS) == 0
    assert sim.count_publishers(contract.CAMERA) == 0


def test_negative_visual_period_is_a_startup_error(ros):
    with pytest.raises(StartupError, match="markers_every"):
        ros.add(SimNode, parameter_overrides=lockstep(markers_every=-1))


def test_demo_writes_a_gif_of_its_first_episode(tmp_path, capfd, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))
    out = tmp_path / "demo.gif"
    argv = ["demo", "--policy", "random", "--episodes", "1", "--gif", str(out)]
    assert cli.main(argv) == 0
    text = capfd.readouterr().out
    match = re.search(r"gif of episode 0 \((\d+) steps, (\d+) frames\): (.+)$", text, re.M)
    assert match, text
    steps, frames = int(match[1]), int(match[2])
    assert match[3] == str(out.resolve())
    assert re.search(rf"^episode 0: return .*, {steps} steps\)$", text, re.M)
    assert frames == render.frame_count(steps, 2) == gif_frames(out)
    assert "warning" not in text


# The columns the plot reads (a run an older version wrote has just these).
EPISODE_FIELDS = ("episode", "step", "return", "length", "outcome", "wall_s", "steps_per_s")
EVAL_FIELDS = ("step", "episode", "mean", "std", "min", "max", "wall_s")


def write_run(folder, episodes=45, evals=3, torn_last_line=False):
    """Small CSVs in the format the training loops write (walker_ros.learning.common.logs)."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    with (folder / "episodes.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(EPISODE_FIELDS)
        step = 0
        for i in range(episodes):
            length = int(rng.integers(50, 1600))
            step += length
            outcome = ("fell", "finished", "time_limit")[i % 3]
            writer.writerow(
                [i, step, round(rng.normal(-50 + 5 * i, 30), 3), length, outcome, i, 90]
            )
        if torn_last_line:
            f.write(f"{episodes},{step + 10},-1")
    with (folder / "evals.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(EVAL_FIELDS)
        for k in range(evals):
            writer.writerow(
                [(k + 1) * 10_000, 15 * k, -90 + 60 * k, 10, -120 + 60 * k, -60 + 60 * k, k]
            )


def test_training_writes_the_columns_the_plot_reads():
    from walker_ros.learning.common import logs

    assert set(EPISODE_FIELDS) <= set(logs.EPISODE_FIELDS)
    assert set(EVAL_FIELDS) <= set(logs.EVAL_FIELDS)


@pytest.mark.parametrize("extra", [[], ["--x", "steps", "--window", "5", "--every", "5"]])
def test_plot_writes_a_png(tmp_path, capsys, extra):
    write_run(tmp_path / "run", torn_last_line=True)
    out = tmp_path / "plots" / "curves.png"
    assert cli.main(["plot", str(tmp_path / "run"), str(out), *extra]) == 0
    assert "45 episodes, 3 evaluations" in capsys.readouterr().out
    with PilImage.open(out) as png:
        assert png.format == "PNG" and png.size == (900, 700)


def test_a_run_with_action_repeat_is_drawn_against_env_steps(tmp_path):
    from walker_ros.cli.plot import read_run

    write_run(tmp_path / "run")
    plain = read_run(tmp_path / "run")
    (tmp_path / "run" / "config.json").write_text('{"td3": {"action_repeat": 3}}')
    repeated = read_run(tmp_path / "run")  # the logs count decisions of 3 env steps each
    np.testing.assert_array_equal(repeated.step, 3 * plain.step)
    np.testing.assert_array_equal(repeated.eval_step, 3 * plain.eval_step)


def test_plot_without_evaluations_still_draws(tmp_path):
    write_run(tmp_path / "run", episodes=5, evals=0)
    assert cli.main(["plot", str(tmp_path / "run"), str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").stat().st_size > 0


def test_plot_without_evaluations_draws_the_training_curve(tmp_path):
    """A tabular run logs no evaluations: its curve is still a figure (the paper's 5 and 6)."""
    write_run(tmp_path / "run")
    (tmp_path / "run" / "evals.csv").unlink()
    assert cli.main(["plot", str(tmp_path / "run"), str(tmp_path / "p.png")]) == 0
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


def test_plot_draws_a_genetic_algorithms_generations(tmp_path, capsys):
    from walker_ros.learning.evolution.evolution import EvolutionConfig
    from walker_ros.learning.evolution.training import train_evolution

    config = EvolutionConfig(population=4, elite=2, generations=3, hidden=(8,), stall_steps=20,
                             eval_interval=2, eval_episodes=1)  # fmt: skip
    train_evolution(config, tmp_path / "ga", log=lambda _: None)
    out = tmp_path / "ga.png"
    assert cli.main(["plot", str(tmp_path / "ga"), str(out)]) == 0
    assert "(3 generations)" in capsys.readouterr().out
    with PilImage.open(out) as png:
        assert png.format == "PNG" and png.size == (900, 500)


@pytest.mark.parametrize("missing", ["dir", "episodes.csv"])
def test_plot_missing_input_is_one_line_error(tmp_path, capsys, missing):
    run = tmp_path / "run"
    if missing != "dir":
        write_run(run)
        (run / missing).unlink()
    assert cli.main(["plot", str(run), str(tmp_path / "p.png")]) == 2
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert not (tmp_path / "p.png").exists()
