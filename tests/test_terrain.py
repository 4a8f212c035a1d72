"""The hardcore terrain's difficulty (`perturb.terrain_difficulty`): nominal is Gymnasium's
BipedalWalkerHardcore-v3 step by step, fewer obstacles below it, a curriculum that ends on
Gymnasium's terrain, and the episode message saying which terrain ran."""

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter

from walker_ros import contract
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.td3 import training
from walker_ros.learning.td3.td3 import TD3Config
from walker_ros.robot import terrain
from walker_ros.robot.perturbations import Conditions, PerturbedEnv, PerturbedWalker, Span
from walker_ros.robot.walker_env import make_env


def hardcore_walker(**values) -> PerturbedWalker:
    return PerturbedWalker(Conditions.parse(values), hardcore=True)


def ground(env) -> list:
    """Every terrain body's vertices: the ground an episode runs on."""
    return [[tuple(v) for v in body.fixtures[0].shape.vertices] for body in env.unwrapped.terrain]


@pytest.mark.parametrize("values", [{}, {"terrain_difficulty": 1.0}], ids=["default", "1.0"])
def test_nominal_difficulty_is_gymnasium_hardcore_step_by_step(values):
    rng = np.random.default_rng(0)
    for seed in (3, 4, 5):
        walker, env = hardcore_walker(**values), make_env(hardcore=True)
        ours, (obs, _) = walker.reset(seed=seed), env.reset(seed=seed)
        conditions_rng = walker.rng.bit_generator.state
        assert ground(walker.env) == ground(env)
        np.testing.assert_array_equal(ours.obs, obs)
        for action in rng.uniform(-1, 1, (300, 4)).astype(np.float32):
            step = walker.step(action)
            obs, reward, terminated, truncated, _ = env.step(action)
            np.testing.assert_array_equal(step.obs, obs)
            assert (step.reward, step.terminated, step.truncated) == (reward, terminated, truncated)
            if step.done:
                break
        assert walker.rng.bit_generator.state == conditions_rng  # nothing drawn for it
        assert sum(walker.terrain.obstacles.values()) == walker.terrain.drawn > 0


def test_difficulty_zero_leaves_grass_where_the_obstacles_were():
    walker, env = hardcore_walker(terrain_difficulty=0.0), make_env(hardcore=True)
    walker.reset(seed=3)
    env.reset(seed=3)
    edges = [b for b in walker.env.unwrapped.terrain if len(b.fixtures[0].shape.vertices) == 2]
    assert len(edges) == len(walker.env.unwrapped.terrain)  # no stump, step or pit polygon
    assert len(ground(env)) > len(edges)
    assert walker.terrain.obstacles == {} and walker.terrain.drawn > 0


def test_a_thinned_terrain_is_drawn_per_reset_from_the_seed():
    kept, drawn, grounds = 0, 0, []
    for _ in range(2):
        walker = hardcore_walker(terrain_difficulty=[0.5, 0.5])
        walker.reset(seed=8)
        grounds.append([ground(walker.env)])
        for _ in range(10):
            walker.reset()
            grounds[-1].append(ground(walker.env))
            kept += sum(walker.terrain.obstacles.values())
            drawn += walker.terrain.drawn
    assert grounds[0] == grounds[1]  # a function of the seed
    assert 0.3 < kept / drawn < 0.7


def test_the_terrain_curriculum_ends_on_gymnasium_hardcore():
    spec = Conditions.parse({"terrain_difficulty": 0.0, "motor_strength": 0.5})
    assert spec.scaled(0.0).spans["terrain_difficulty"] == Span(0.0, 0.0)
    assert spec.scaled(0.5).spans["terrain_difficulty"] == Span(0.5, 0.5)
    assert spec.scaled(1.0).spans["terrain_difficulty"] == Span(1.0, 1.0)
    assert spec.scaled(0.0).spans["motor_strength"] == Span(1.0, 1.0)  # the others widen
    env = PerturbedEnv(spec, hardcore=True)
    env.set_difficulty(1.0)
    env.reset(seed=1)
    assert env.walker.in_force() == {"motor_strength": 0.5}


def test_the_difficulty_is_in_force_only_on_hardcore():
    normal = PerturbedWalker(Conditions.parse({"terrain_difficulty": 0.5}))
    normal.reset(seed=1)
    assert normal.in_force() == {} and normal.terrain.drawn == 0
    hardcore = hardcore_walker(terrain_difficulty=0.5)
    hardcore.reset(seed=1)
    assert hardcore.in_force() == {"terrain_difficulty": 0.5}


def test_each_obstacle_is_noted_where_it_starts():
    walker = hardcore_walker()
    walker.reset(seed=5)
    starts = walker.terrain.starts
    assert [x for x, _ in starts] == sorted(x for x, _ in starts)
    assert len(starts) == sum(walker.terrain.obstacles.values())
    polygons = [b for b in ground(walker.env) if len(b) == 4]
    for x, kind in starts:  # each obstacle's first polygon has its left edge there (float32)
        assert any(abs(min(v[0] for v in poly) - x) < 1e-4 for poly in polygons), (x, kind)
    first, kind = starts[0]
    assert walker.terrain.reached(first - terrain.REACH - 0.01) == ""
    assert walker.terrain.reached(first - terrain.REACH + 0.01) == kind
    assert walker.terrain.reached(starts[1][0] + 0.5) == starts[1][1]


def test_a_gymnasium_whose_generator_changed_is_an_error(monkeypatch):
    monkeypatch.setattr(terrain, "_OBSTACLE_DRAW", (9, 9))
    with pytest.raises(RuntimeError, match="no longer matches this Gymnasium"):
        hardcore_walker().reset(seed=1)


def test_the_episode_message_says_which_terrain_ran(ros):
    episodes = []

    def listener(**kwargs) -> Node:
        node = Node("listener", **kwargs)
        on_episode = lambda m: episodes.append(contract.episode_summary(m))  # noqa: E731
        node.create_subscription(DiagnosticArray, contract.EPISODE, on_episode, contract.STEP_QOS)
        return node

    ros.add(listener)
    sim = ros.add_sim(hardcore=True, **{"perturb.terrain_difficulty": 0.5})
    assert ros.spin_until(lambda: sim.episode_pub.get_subscription_count() > 0)
    obstacles = dict(sim.sim.terrain.obstacles)
    sim.reset_episode()
    sim.set_parameters([Parameter("hardcore", value=False)])
    sim.reset_episode()  # ends the second hardcore episode
    sim.reset_episode()
    assert ros.spin_until(lambda: len(episodes) == 3)
    assert (episodes[0].terrain, episodes[0].obstacles) == ("hardcore", obstacles)
    assert sum(obstacles.values()) > 0 and episodes[0].conditions == {"terrain_difficulty": 0.5}
    assert (episodes[2].terrain, episodes[2].obstacles, episodes[2].conditions) == (
        "normal",
        {},
        {},
    )


def test_training_on_thinned_terrain_evaluates_on_gymnasium_hardcore(tmp_path, monkeypatch):
    evaluated = []
    evaluate = training._evaluate
    monkeypatch.setattr(training, "_evaluate", lambda *a: evaluated.append(a[-1]) or evaluate(*a))
    conditions = {"terrain_difficulty": "0", "motor_strength": "0.5"}
    cfg = training.TrainConfig(
        total_steps=200,
        out_dir=str(tmp_path),
        eval_interval=100,
        eval_episodes=1,
        hardcore=True,
        conditions=conditions,
        curriculum_steps=1000,
        collect_in_worker=False,
    )
    agent = TD3Config(batch_size=16, learning_starts=100, hidden=(16, 16))
    training.train_td3(EnvSpec(True, conditions), cfg, agent, log=lambda _: None)
    in_force = [Conditions.parse(spans) for spans in evaluated]
    assert in_force == [Conditions.parse({"motor_strength": 0.5})] * 2
