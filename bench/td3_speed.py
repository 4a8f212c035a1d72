"""TD3 training speed: walker_ros's TD3 and Stable-Baselines3's TD3, same hyperparameters,
same env, same machine, one run. Prints env steps/s of both and the ratio. Not a test.

Usage: python bench/td3_speed.py [--steps 1500] [--warmup 500] [--batch 256] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from walker_ros.learning.common.collection import Collector, Exploration
from walker_ros.learning.td3.td3 import TD3, TD3Config
from walker_ros.robot.walker_env import make_env


def ours(steps: int, warmup: int, cfg: TD3Config) -> float:
    """Env steps/s of walker_ros's loop (the collector's step, one update) after the warm-up."""
    torch.set_flush_denormal(True)
    agent = TD3(24, 4, cfg, seed=0)
    exploration = Exploration(4, cfg.exploration_noise, random_steps=warmup)
    collector = Collector([make_env()], exploration, seed=0, step=0, episode=0)
    start = None
    for step in range(warmup + steps):
        if step == warmup:
            start = time.perf_counter()
        chunk = collector.collect(agent.predict, 1)  # one env: one transition
        agent.buffer.add(
            chunk.obs[0],
            chunk.actions[0],
            float(chunk.rewards[0]),
            chunk.next_obs[0],
            bool(chunk.terminated[0]),
        )
        if step >= cfg.learning_starts:
            agent.update()
    collector.close()
    return steps / (time.perf_counter() - start)


def stable_baselines3(steps: int, warmup: int, cfg: TD3Config) -> float:
    from stable_baselines3 import TD3 as SB3TD3
    from stable_baselines3.common.noise import NormalActionNoise

    model = SB3TD3(
        "MlpPolicy",
        make_env(),
        learning_rate=cfg.actor_lr,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size,
        tau=cfg.tau,
        gamma=cfg.gamma,
        train_freq=1,
        gradient_steps=1,
        policy_delay=cfg.policy_delay,
        target_policy_noise=cfg.policy_noise,
        target_noise_clip=cfg.noise_clip,
        action_noise=NormalActionNoise(np.zeros(4), cfg.exploration_noise * np.ones(4)),
        policy_kwargs={"net_arch": list(cfg.hidden)},
        seed=0,
        device="cpu",
    )
    model.learn(total_timesteps=warmup)
    start = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1500, help="timed env steps per learner")
    parser.add_argument("--warmup", type=int, default=500, help="untimed steps (random actions)")
    parser.add_argument("--batch", type=int, default=256, help="batch size (RL Zoo: 256)")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cfg = TD3Config(batch_size=args.batch, learning_starts=args.warmup)
    sb3 = stable_baselines3(args.steps, args.warmup, cfg)
    mine = ours(args.steps, args.warmup, cfg)
    print(f"batch {args.batch}, {args.threads} thread(s), 400-300 nets, one update per step")
    print(f"stable-baselines3 TD3  {sb3:7.1f} steps/s   1.00x")
    print(f"walker_ros TD3         {mine:7.1f} steps/s   {mine / sb3:.2f}x")


if __name__ == "__main__":
    main()
