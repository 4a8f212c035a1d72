"""The Gymnasium Env over the sim's topics: a valid Env that equals the plain one."""

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from rclpy.parameter import Parameter

from walker_ros.nodes.sim import SimNode
from walker_ros.robot.walker_env import make_env
from walker_ros.ros_env import RosWalkerEnv, SimNotResponding


@pytest.fixture
def ros_env(ros):
    ros.add(SimNode, parameter_overrides=[Parameter("mode", value="lockstep")])
    env = RosWalkerEnv(context=ros.context, executor=ros.executor)
    yield env
    env.close()


def test_passes_the_gymnasium_env_checker(ros_env):
    check_env(ros_env, skip_render_check=True)


@pytest.mark.slow
def test_equals_a_plain_env_with_the_same_seeds_and_actions(ros_env):
    """Seeding starts a fresh world (Box2D keeps state across resets), as a new env does."""
    rng = np.random.default_rng(0)
    for seed in (4, None, 9):
        if seed is not None:
            plain = make_env()
        obs, _ = ros_env.reset(seed=seed)
        expected, _ = plain.reset(seed=seed)
        np.testing.assert_allclose(obs, expected, atol=1e-5, rtol=0)
        done = False
        while not done:
            action = rng.uniform(-1, 1, 4).astype(np.float32)
            obs, reward, terminated, truncated, _ = ros_env.step(action)
            expected, exp_reward, exp_terminated, exp_truncated, _ = plain.step(action)
            np.testing.assert_allclose(obs, expected, atol=1e-5, rtol=0)
            assert reward == pytest.approx(exp_reward, abs=1e-9)
            assert (terminated, truncated) == (exp_terminated, exp_truncated)
            done = terminated or truncated


def test_a_third_party_learner_trains_on_it(ros_env):
    from stable_baselines3 import TD3

    model = TD3(
        "MlpPolicy",
        ros_env,
        learning_starts=50,
        batch_size=32,
        seed=0,
        policy_kwargs={"net_arch": [32, 32]},
        device="cpu",
    )
    model.learn(total_timesteps=150)
    assert model.num_timesteps == 150


def test_no_sim_is_a_clear_timeout(ros):
    with pytest.raises(SimNotResponding, match="set_parameters"):
        RosWalkerEnv(namespace="/nobody", context=ros.context, executor=ros.executor, timeout=1)


def test_under_conditions_it_equals_the_in_process_env(ros):
    """A command that runs two physics steps, a delay: episodes end where PerturbedEnv's do."""
    from walker_ros.robot.perturbations import Conditions, PerturbedEnv

    values = {"control_period": 2, "command_delay": 1}
    ros.add(
        SimNode,
        parameter_overrides=[Parameter("mode", value="lockstep")]
        + [Parameter(f"perturb.{k}", value=v) for k, v in values.items()],
    )
    env = RosWalkerEnv(context=ros.context, executor=ros.executor)
    local = PerturbedEnv(Conditions.parse(values))
    rng = np.random.default_rng(1)
    try:
        for seed in (3, None):
            if seed is not None:
                local = PerturbedEnv(Conditions.parse(values))
            obs, _ = env.reset(seed=seed)
            expected, _ = local.reset(seed=seed)
            done = False
            while not done:
                action = rng.uniform(-1, 1, 4).astype(np.float32) * 0.5
                obs, reward, terminated, truncated, info = env.step(action)
                expected, exp_reward, exp_terminated, exp_truncated, exp_info = local.step(action)
                np.testing.assert_allclose(obs, expected, atol=1e-5, rtol=0)
                assert reward == pytest.approx(exp_reward, abs=1e-9)
                assert (terminated, truncated) == (exp_terminated, exp_truncated)
                assert info["outcome"] in (exp_info["outcome"], "running")
                done = terminated or truncated
            assert info["outcome"] == exp_info["outcome"]
    finally:
        env.close()
