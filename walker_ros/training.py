"""The TD3 training loop over any Gymnasium Env: CSV logs, periodic evaluation, atomic
checkpoints and resume. No ROS: the trainer node hands it a local env or one over topics."""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from walker_ros.agents.td3 import TD3, TD3Config, load_tensors, save_tensors

EPISODE_FIELDS = ("episode", "step", "return", "length", "outcome", "wall_s", "steps_per_s")
EVAL_FIELDS = ("step", "episode", "mean", "std", "min", "max", "wall_s")


@dataclass
class TrainConfig:
    """How long to train and what to write; the learner's own settings are TD3Config."""

    total_steps: int = 500_000
    """Environment steps to collect in all (a resumed run counts the steps it already did)."""
    seed: int = 0
    """Seeds the learner and the first env reset; later resets continue the env's RNG."""
    out_dir: str = "runs/td3"
    """Folder for episodes.csv, evals.csv, checkpoint.pt, best.pt and final.pt."""
    checkpoint_interval: int = 25_000
    """Steps between full checkpoints (learner, optimisers, replay buffer, RNGs)."""
    eval_interval: int = 10_000
    """Steps between deterministic evaluations; 0 disables them."""
    eval_episodes: int = 10
    """Episodes per evaluation, on seeds eval_seed, eval_seed + 1, ..."""
    eval_seed: int = 1_000_000
    """First seed of the fixed evaluation episodes (kept apart from training seeds)."""
    fall_reward: float | None = None
    """Training-only reward for a fall instead of the env's -100 (None keeps -100)."""
    torch_threads: int = 1
    """Intra-op threads; 1 is fastest on a busy 2-core machine."""


def episode_outcome(terminated: bool, reward: float) -> str:
    """'fell', 'finished' or 'time_limit': BipedalWalker gives exactly -100 for a fall."""
    if not terminated:
        return "time_limit"
    return "fell" if reward == -100.0 else "finished"


def evaluate_policy(
    act: Callable[[np.ndarray], np.ndarray], env: gym.Env, episodes: int, seed: int
) -> list[tuple[float, str]]:
    """(return, outcome) of each deterministic episode on seeds seed, seed + 1, ..."""
    results = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        results.append((total, episode_outcome(terminated, float(reward))))
    return results


class _CsvLog:
    """Append-only CSV that survives restarts (header written once)."""

    def __init__(self, path: Path, fields: tuple[str, ...]):
        new = not path.exists()
        self.file = path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=fields)
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow(row)
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def train_td3(
    env: gym.Env,
    cfg: TrainConfig,
    agent_cfg: TD3Config | None = None,
    eval_env: gym.Env | None = None,
    log: Callable[[str], None] = print,
    on_episode: Callable[[dict], None] | None = None,
) -> TD3:
    """Train until cfg.total_steps, resuming from out_dir/checkpoint.pt if it exists."""
    torch.set_num_threads(cfg.torch_threads)
    torch.set_flush_denormal(True)  # subnormal Adam state is slow on CPU
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    agent = TD3(env.observation_space.shape[0], env.action_space.shape[0], agent_cfg, cfg.seed)
    step, episode = 0, 0
    checkpoint = out / "checkpoint.pt"
    if checkpoint.exists():
        state = load_tensors(checkpoint)
        agent.load_training_state(state["agent"])
        step, episode = int(state["step"]), int(state["episode"])
        log(f"resumed from {checkpoint} at step {step}, episode {episode}")
    (out / "config.json").write_text(
        json.dumps(
            {"train": dataclasses.asdict(cfg), "td3": dataclasses.asdict(agent.config)}, indent=2
        )
    )
    episodes_log = _CsvLog(out / "episodes.csv", EPISODE_FIELDS)
    evals_log = _CsvLog(out / "evals.csv", EVAL_FIELDS)
    best_mean = max((float(r["mean"]) for r in _read_csv(out / "evals.csv")), default=-np.inf)
    start_time, start_step = time.perf_counter(), step

    # A resumed run cannot restore the env's internal RNG: it reseeds with seed + episode.
    obs, _ = env.reset(seed=cfg.seed + episode)
    ep_return, ep_len = 0.0, 0
    while step < cfg.total_steps:
        action = agent.explore(obs, step)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        train_reward = float(reward)
        if cfg.fall_reward is not None and terminated and reward == -100.0:
            train_reward = cfg.fall_reward
        agent.buffer.add(obs, action, train_reward, next_obs, terminated)
        obs = next_obs
        ep_return += float(reward)
        ep_len += 1
        step += 1
        if step > agent.config.learning_starts:
            agent.update()

        if terminated or truncated:
            wall = time.perf_counter() - start_time
            row = {
                "episode": episode,
                "step": step,
                "return": round(ep_return, 3),
                "length": ep_len,
                "outcome": episode_outcome(terminated, float(reward)),
                "wall_s": round(wall, 1),
                "steps_per_s": round((step - start_step) / max(wall, 1e-9), 1),
            }
            episodes_log.write(row)
            if on_episode is not None:
                on_episode(row)
            episode += 1
            obs, _ = env.reset()
            ep_return, ep_len = 0.0, 0

        if eval_env is not None and cfg.eval_interval and step % cfg.eval_interval == 0:
            results = evaluate_policy(agent.predict, eval_env, cfg.eval_episodes, cfg.eval_seed)
            returns = np.array([r for r, _ in results])
            evals_log.write(
                {
                    "step": step,
                    "episode": episode,
                    "mean": round(float(returns.mean()), 3),
                    "std": round(float(returns.std()), 3),
                    "min": round(float(returns.min()), 3),
                    "max": round(float(returns.max()), 3),
                    "wall_s": round(time.perf_counter() - start_time, 1),
                }
            )
            log(f"step {step}: eval mean {returns.mean():.1f} +- {returns.std():.1f}")
            if returns.mean() > best_mean:
                best_mean = float(returns.mean())
                save_tensors(agent.policy_state(), out / "best.pt")
        if step % cfg.checkpoint_interval == 0 or step == cfg.total_steps:
            # Checkpoints land between episodes' steps; the partial episode is not replayed.
            save_tensors(
                {"agent": agent.training_state(), "step": step, "episode": episode},
                checkpoint,
            )
    save_tensors(agent.policy_state(), out / "final.pt")
    episodes_log.close()
    evals_log.close()
    return agent


def _read_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))
