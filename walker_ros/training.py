"""The TD3 training loop over any Gymnasium Env: CSV logs, periodic evaluation, atomic
checkpoints and resume. No ROS: the trainer node hands it a local env or one over topics."""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from walker_ros.agents.errors import ModelError
from walker_ros.agents.td3 import TD3, NumpyActor, TD3Config, load_tensors, save_tensors
from walker_ros.command_history import CommandHistory, HistoryAct
from walker_ros.evaluation import evaluate
from walker_ros.perturbations import Conditions
from walker_ros.walker_env import FALL_REWARD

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
    """Episodes per evaluation: reset(seed=eval_seed), then plain resets (as `evaluate`)."""
    eval_seed: int = 1_000_000
    """First seed of the fixed evaluation episodes (kept apart from training seeds)."""
    fall_reward: float | None = None
    """Training-only reward for a fall instead of the env's -100 (None keeps -100)."""
    hardcore: bool = False
    """Evaluate on BipedalWalkerHardcore-v3 (the training env is the caller's)."""
    torch_threads: int = 1
    """Intra-op threads; 1 is fastest on a busy 2-core machine."""
    dataset: str | None = None
    """An npz of recorded transitions (`walker-ros bag export`) put in the replay buffer first."""
    offline_updates: int = 0
    """Gradient steps on the buffer before any env step (with `dataset`: offline training)."""
    conditions: dict[str, str] = dataclasses.field(default_factory=dict)
    """Real-robot conditions for evaluation ({name: 'value' or 'low..high'}, see
    walker_ros.perturbations); the training env is the caller's."""
    warm_start: str | None = None
    """A TD3 policy file whose actor the learner starts from (see TD3.warm_start)."""
    curriculum_steps: int = 0
    """Envs with set_difficulty (PerturbedEnv) widen their conditions from nominal to full
    over this many steps (0: full from the start)."""


def step_outcome(terminated: bool, reward: float, info: dict) -> str:
    """The env's own 'outcome' (RosWalkerEnv, PerturbedEnv) or the reward's reading of it."""
    return info.get("outcome") or episode_outcome(terminated, reward)


def episode_outcome(terminated: bool, reward: float) -> str:
    """'fell', 'finished' or 'time_limit': BipedalWalker gives exactly -100 for a fall."""
    if not terminated:
        return "time_limit"
    return "fell" if reward == FALL_REWARD else "finished"


class _CsvLog:
    """Append-only CSV that survives restarts (header written once)."""

    def __init__(self, path: Path, fields: tuple[str, ...]):
        new = not path.exists()
        self.file = path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=fields, extrasaction="ignore")
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow(row)
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def load_dataset(agent: TD3, path: str | Path, fall_reward: float | None = None) -> int:
    """Add an exported dataset's transitions to the replay buffer; ModelError when unusable."""
    try:
        with np.load(path, allow_pickle=False) as data:
            columns = {k: data[k] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    except (OSError, ValueError, KeyError) as err:
        raise ModelError(f"{path}: not a walker_ros dataset ({err})") from None
    n = len(columns["reward"])
    if columns["obs"].shape != (n, agent.obs_dim) or columns["action"].shape != (n, agent.act_dim):
        raise ModelError(f"{path}: dataset shapes do not match the learner")
    for obs, action, reward, next_obs, terminated in zip(*columns.values()):
        if fall_reward is not None and terminated and reward == FALL_REWARD:
            reward = fall_reward
        agent.buffer.add(obs, action, float(reward), next_obs, bool(terminated))
    return n


def step_all(envs: list[gym.Env], actions: list[np.ndarray]) -> list[tuple]:
    """One step of every env. Envs with send/receive (RosWalkerEnv) get all commands first,
    so sims in other processes step in parallel, as a vector env."""
    if all(hasattr(env, "send") for env in envs):
        for env, action in zip(envs, actions):
            env.send(action)
        return [env.receive() for env in envs]
    return [env.step(action) for env, action in zip(envs, actions)]


def train_td3(
    env: gym.Env | list[gym.Env],
    cfg: TrainConfig,
    agent_cfg: TD3Config | None = None,
    log: Callable[[str], None] = print,
    on_episode: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] = lambda: False,
) -> TD3:
    """Train until cfg.total_steps (or should_stop()), resuming from out_dir/checkpoint.pt.

    `env` may be a list: each step collects one transition from every env, and the learner
    makes one update per transition, as with a single env.
    """
    envs = env if isinstance(env, list) else [env]
    torch.set_num_threads(cfg.torch_threads)
    torch.set_flush_denormal(True)  # subnormal Adam state is slow on CPU
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    space = envs[0]
    agent = TD3(space.observation_space.shape[0], space.action_space.shape[0], agent_cfg, cfg.seed)
    history = CommandHistory.length_for(agent.obs_dim)
    conditions = Conditions.parse(cfg.conditions)
    step, episode = 0, 0
    checkpoint = out / "checkpoint.pt"
    if checkpoint.exists():
        state = load_tensors(checkpoint)
        agent.load_training_state(state["agent"])
        step, episode = int(state["step"]), int(state["episode"])
        log(f"resumed from {checkpoint} at step {step}, episode {episode}")
    elif cfg.warm_start:
        agent.warm_start(cfg.warm_start)
        log(f"actor starts from {cfg.warm_start}")
    if cfg.dataset and not checkpoint.exists():
        n = load_dataset(agent, cfg.dataset, cfg.fall_reward)
        log(f"replay buffer starts with {n} transitions from {cfg.dataset}")
        for _ in range(cfg.offline_updates):
            agent.update()
    (out / "config.json").write_text(
        json.dumps(
            {"train": dataclasses.asdict(cfg), "td3": dataclasses.asdict(agent.config)}, indent=2
        )
    )
    episodes_log = _CsvLog(out / "episodes.csv", EPISODE_FIELDS)
    evals_log = _CsvLog(out / "evals.csv", EVAL_FIELDS)
    best_mean = max((float(r["mean"]) for r in _read_csv(out / "evals.csv")), default=-np.inf)
    start_time, start_step = time.perf_counter(), step

    def save_checkpoint() -> None:
        # Between steps; an episode in progress is not replayed on resume.
        save_tensors(
            {"agent": agent.training_state(), "step": step, "episode": episode}, checkpoint
        )

    # A resumed run cannot restore an env's internal RNG: it reseeds with seed + episode.
    obs = [e.reset(seed=cfg.seed + episode + i)[0] for i, e in enumerate(envs)]
    ep_return, ep_len = [0.0] * len(envs), [0] * len(envs)
    losses: dict[str, list[float]] = {"critic_loss": [], "actor_loss": []}
    # On a terminal only (disable=None): steps/s, elapsed, remaining, the last evaluation.
    bar = tqdm(total=cfg.total_steps, initial=step, unit="step", disable=None, file=sys.stderr)
    curriculum = [e.unwrapped for e in envs if hasattr(e.unwrapped, "set_difficulty")]
    while step < cfg.total_steps and not should_stop():
        if cfg.curriculum_steps and step < cfg.curriculum_steps + len(envs):
            for env_ in curriculum:
                env_.set_difficulty(min(1.0, step / cfg.curriculum_steps))
        actions = [agent.explore(o, step) for o in obs]
        for i, (next_obs, reward, terminated, truncated, info) in enumerate(
            step_all(envs, actions)
        ):
            outcome = step_outcome(terminated, float(reward), info)
            train_reward = float(reward)
            if cfg.fall_reward is not None and outcome == "fell":
                train_reward += cfg.fall_reward - FALL_REWARD  # only the fall's part changes
            agent.buffer.add(obs[i], actions[i], train_reward, next_obs, terminated)
            obs[i] = next_obs
            ep_return[i] += float(reward)
            ep_len[i] += 1
            step += 1
            if step > agent.config.learning_starts:
                for name, value in agent.update().items():
                    losses[name].append(value)
            if terminated or truncated:
                wall = time.perf_counter() - start_time
                row = {
                    "episode": episode,
                    "step": step,
                    "return": round(ep_return[i], 3),
                    "length": ep_len[i],
                    "outcome": outcome,
                    "wall_s": round(wall, 1),
                    "steps_per_s": round((step - start_step) / max(wall, 1e-9), 1),
                    **{k: float(np.mean(v)) if v else float("nan") for k, v in losses.items()},
                }
                losses = {k: [] for k in losses}
                episodes_log.write(row)
                if on_episode is not None:
                    on_episode(row)
                episode += 1
                bar.update(step - bar.n)
                obs[i], _ = envs[i].reset()
                ep_return[i], ep_len[i] = 0.0, 0
            if cfg.eval_interval and step % cfg.eval_interval == 0:
                actor = NumpyActor(agent.actor)  # a snapshot, fast at batch size 1
                act = HistoryAct(actor, history) if history else actor
                result = evaluate(
                    act, cfg.eval_episodes, cfg.eval_seed, cfg.hardcore, conditions=conditions
                )
                returns = np.array(result.returns)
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
                bar.set_postfix_str(f"eval {returns.mean():.1f}")
                if returns.mean() > best_mean:
                    best_mean = float(returns.mean())
                    save_tensors(agent.policy_state(), out / "best.pt")
            if step % cfg.checkpoint_interval == 0:
                save_checkpoint()
    bar.close()
    save_checkpoint()
    if step >= cfg.total_steps:
        save_tensors(agent.policy_state(), out / "final.pt")
    episodes_log.close()
    evals_log.close()
    return agent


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
) -> Path:
    """Q-learning ('qlearning') or Monte Carlo ('mc') with the default settings, logged to
    OUT/episodes.csv like TD3; the table goes to OUT/model.npz. Returns the model path.

    Like TD3 it resumes from OUT/checkpoint.npz, which it writes every `checkpoint_interval`
    episodes and when it ends (all episodes done or should_stop()); a resumed run appends to
    episodes.csv."""
    from walker_ros.agents import tabular

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    episodes_log = _CsvLog(out / "episodes.csv", EPISODE_FIELDS)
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
            config = tabular.QLearningConfig(episodes=episodes, seed=seed)
            agent = tabular.train_qlearning(env, config, log_episode, **options)
        elif algorithm == "mc":
            config = tabular.MonteCarloConfig(episodes=episodes, seed=seed)
            agent = tabular.train_monte_carlo(env, config, log_episode, **options)
        else:
            raise ValueError(f"unknown tabular algorithm {algorithm!r}")
    finally:
        episodes_log.close()
    (out / "config.json").write_text(json.dumps({algorithm: dataclasses.asdict(config)}, indent=2))
    model = out / "model.npz"
    agent.save(model)
    return model


def _read_csv(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))
