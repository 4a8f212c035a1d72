"""The DQN's loop: epsilon-greedy steps in one env, an update every few, periodic
evaluation, checkpoint.pt (resume), best.pt, final.pt and snapshots."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from walker_ros.deployment.numpy_policies import GreedyPolicy
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.learning.common.checkpoints import load_tensors, save_policy, save_tensors
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.common.logs import (
    EPISODE_FIELDS,
    EVAL_FIELDS,
    CsvLog,
    Scalars,
    read_csv,
    summary_row,
    wall_s_before,
)
from walker_ros.learning.dqn.dqn import DQN, DQNConfig
from walker_ros.robot.walker_env import FALL_REWARD

DQN_EPISODE_FIELDS = (*EPISODE_FIELDS, "loss")


def train_dqn(
    spec: EnvSpec,
    config: DQNConfig,
    out_dir: str | Path,
    total_steps: int,
    seed: int = 0,
    eval_interval: int = 20_000,
    eval_episodes: int = 10,
    checkpoint_interval: int = 20_000,
    log: Callable[[str], None] = print,
    on_episode: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    eval_seed: int = 1_000_000,
    snapshot_interval: int = 0,
    tensorboard_log: str | Path | None = None,
) -> DQN:
    """Learn until total_steps or should_stop(), resuming from OUT/checkpoint.pt; the best
    evaluated policy is OUT/best.pt, the last OUT/final.pt when the steps are done, and every
    snapshot_interval steps one is kept for model selection (OUT/snapshots/dqn_STEP.pt).
    With `tensorboard_log` the episodes' and evaluations' rows are TensorBoard scalars there."""
    torch.set_num_threads(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = spec()
    agent = DQN(env.observation_space.shape[0], env.action_space.shape[0], config, seed)
    step = episode = 0
    checkpoint, state = out / "checkpoint.pt", None
    if checkpoint.exists():
        state = load_tensors(checkpoint)
        try:
            agent.load_training_state(state["agent"])
        except (ModelError, KeyError, RuntimeError) as err:
            raise ModelError(f"{checkpoint}: not this run's checkpoint ({err})") from None
        step, episode = int(state["step"]), int(state["episode"])
        log(f"resumed from {checkpoint} at step {step}, episode {episode}")
    (out / "config.json").write_text(json.dumps({"dqn": dataclasses.asdict(config)}, indent=2))
    wall_before = wall_s_before(state, out / "episodes.csv")
    scalars = Scalars(tensorboard_log) if tensorboard_log else None
    episodes_log = CsvLog(out / "episodes.csv", DQN_EPISODE_FIELDS, scalars)
    evals_log = CsvLog(out / "evals.csv", EVAL_FIELDS, scalars)
    best_mean = max((float(r["mean"]) for r in read_csv(out / "evals.csv")), default=-np.inf)
    start, start_step = time.perf_counter(), step

    def save_checkpoint() -> None:
        state = {"agent": agent.training_state(), "step": step, "episode": episode}
        save_tensors(state | {"wall_s": wall_s()}, checkpoint)

    def wall_s() -> float:
        """The run's training time so far, across its processes."""
        return round(wall_before + time.perf_counter() - start, 1)

    def save_policy_now(path: Path) -> None:  # with its deployed .npz
        save_policy(agent.policy_state() | {"record": {"step": step, "wall_s": wall_s()}}, path)

    try:
        while step < total_steps and not should_stop():
            obs, _ = env.reset(seed=seed + episode)  # a resumed run starts its next episode anew
            total, length, losses, done = 0.0, 0, [], False
            while not done and step < total_steps and not should_stop():
                fraction = min(1.0, step / max(1, config.epsilon_steps))
                epsilon = config.epsilon_start + fraction * (
                    config.epsilon_end - config.epsilon_start
                )
                bins = agent.act(obs, epsilon if step >= config.learning_starts else 1.0)
                next_obs, reward, terminated, truncated, _ = env.step(agent.levels[bins])
                total += reward
                fell = terminated and reward == FALL_REWARD
                if fell and config.fall_reward is not None:
                    reward = config.fall_reward
                agent.add(obs, bins, reward, next_obs, terminated)
                obs, step, length = next_obs, step + 1, length + 1
                done = terminated or truncated
                if step >= config.learning_starts and step % config.update_every == 0:
                    losses.append(agent.update())
                if eval_interval and step % eval_interval == 0:
                    policy = GreedyPolicy(agent.policy_state())
                    summary = evaluate(policy, eval_episodes, eval_seed, spec.hardcore).summary()
                    evals_log.write(
                        {"step": step, "episode": episode}
                        | summary_row(summary)
                        | {"wall_s": wall_s()}
                    )
                    log(f"step {step}: eval mean {summary['mean']:.1f} +- {summary['std']:.1f}")
                    if summary["mean"] > best_mean:
                        best_mean = summary["mean"]
                        save_policy_now(out / "best.pt")
                if snapshot_interval and step % snapshot_interval == 0:
                    save_policy_now(out / "snapshots" / f"dqn_{step:07d}.pt")
                if step % checkpoint_interval == 0:
                    save_checkpoint()
            if not done:  # stopped or out of steps mid-episode: it is not logged
                break
            wall = time.perf_counter() - start
            outcome = "fell" if fell else "finished" if terminated else "time_limit"
            row = {
                "episode": episode,
                "step": step,
                "return": round(total, 3),
                "length": length,
                "outcome": outcome,
                "wall_s": round(wall_before + wall, 1),
                "steps_per_s": round((step - start_step) / max(wall, 1e-9), 1),
                "loss": round(float(np.mean(losses)), 5) if losses else "",
            }
            episodes_log.write(row)
            if on_episode is not None:
                on_episode(row)
            episode += 1
    finally:
        save_checkpoint()
        if step >= total_steps:
            save_policy_now(out / "final.pt")
        episodes_log.close()
        evals_log.close()
        if scalars is not None:
            scalars.close()
        env.close()
    return agent
