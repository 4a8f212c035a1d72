"""The tabular learners' run: a run folder with episodes.csv, checkpoint.npz (resume) and
model.npz around tabular.py's episode loops. Plain numpy, no torch."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym

from walker_ros.learning.common.logs import EPISODE_FIELDS, CsvLog, Scalars
from walker_ros.learning.tabular.tabular import (
    MonteCarloConfig,
    QLearningConfig,
    train_monte_carlo,
    train_qlearning,
)


def train_tabular(
    algorithm: str,
    env: gym.Env,
    episodes: int,
    seed: int,
    out_dir: str | Path,
    on_episode: Callable[[dict], None] | None = None,
    *,
    checkpoint_interval: int = 50,
    should_stop: Callable[[], bool] = lambda: False,
    log: Callable[[str], None] = print,
    tensorboard_log: str | Path | None = None,
) -> Path:
    """Q-learning ('qlearning') or Monte Carlo ('mc') with the default settings, logged to
    OUT/episodes.csv like TD3; the table goes to OUT/model.npz. Returns the model path.

    Like TD3 it resumes from OUT/checkpoint.npz, which it writes every `checkpoint_interval`
    episodes and when it ends (all episodes done or should_stop()); a resumed run appends to
    episodes.csv. With `tensorboard_log` the episodes' rows are TensorBoard scalars there."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scalars = Scalars(tensorboard_log) if tensorboard_log else None
    episodes_log = CsvLog(out / "episodes.csv", EPISODE_FIELDS, scalars)
    run_steps, start = 0, time.perf_counter()

    def log_episode(info: dict) -> None:
        nonlocal run_steps
        run_steps += info["length"]
        wall = time.perf_counter() - start
        row = {
            "episode": info["episode"],
            "step": info["step"],
            "return": round(info["return"], 3),
            "length": info["length"],
            # Training episodes are capped (tabular max_episode_steps): a cap is a time limit.
            "outcome": "fell"
            if info["fell"]
            else "finished"
            if info["terminated"]
            else "time_limit",
            "wall_s": round(wall, 1),
            "steps_per_s": round(run_steps / max(wall, 1e-9), 1),
        }
        episodes_log.write(row)
        if on_episode is not None:
            on_episode(row)

    options = dict(
        checkpoint=out / "checkpoint.npz",
        checkpoint_interval=checkpoint_interval,
        should_stop=should_stop,
        log=log,
    )
    try:
        if algorithm == "qlearning":
            config = QLearningConfig(episodes=episodes, seed=seed)
            agent = train_qlearning(env, config, log_episode, **options)
        elif algorithm == "mc":
            config = MonteCarloConfig(episodes=episodes, seed=seed)
            agent = train_monte_carlo(env, config, log_episode, **options)
        else:
            raise ValueError(f"unknown tabular algorithm {algorithm!r}")
    finally:
        episodes_log.close()
        if scalars is not None:
            scalars.close()
    (out / "config.json").write_text(json.dumps({algorithm: dataclasses.asdict(config)}, indent=2))
    model = out / "model.npz"
    agent.save(model)
    return model
