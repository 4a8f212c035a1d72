"""TD3's loop over any Gymnasium Env: collection inline or in a worker process, one update per
transition, CSV logs, periodic evaluation, atomic checkpoints and resume. No ROS: the trainer
node hands it a local env or one over topics."""

from __future__ import annotations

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

from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.learning.common.checkpoints import load_tensors, save_policy, save_tensors
from walker_ros.learning.common.collection import Exploration, InlineCollector, WorkerCollector
from walker_ros.learning.common.hardware import (
    choose_compile,
    choose_device,
    choose_precision,
    cpu_name,
    device_name,
    precision_reason,
)
from walker_ros.learning.common.logs import (
    EPISODE_FIELDS,
    EVAL_FIELDS,
    CsvLog,
    Scalars,
    read_csv,
    summary_row,
    wall_s_before,
)
from walker_ros.learning.common.worker import Worker
from walker_ros.learning.td3.td3 import TD3, TD3Config, deployed, numpy_actor
from walker_ros.robot.action_repeat import repeat_of
from walker_ros.robot.memory import memory_of
from walker_ros.robot.perturbations import EASING_CONDITIONS, Conditions
from walker_ros.robot.walker_env import FALL_REWARD, EnvUnavailable


@dataclass
class TrainConfig:
    """How long to train and what to write; the learner's own settings are TD3Config."""

    total_steps: int = 500_000
    """Environment steps to collect in all (a resumed run counts the steps it already did)."""
    seed: int = 0
    """Seeds the learner and the first env reset; later resets continue the env's RNG."""
    out_dir: str = "runs/td3"
    """Folder for episodes.csv, evals.csv, checkpoint.pt, best.pt, final.pt (and solved.*)."""
    checkpoint_interval: int = 25_000
    """Steps between full checkpoints (learner, optimisers, replay buffer, RNGs)."""
    snapshot_interval: int = 0
    """Steps between snapshots kept for model selection: snapshots/actor_N.pt and
    snapshots/target_N.pt (the Polyak-averaged actor), policy files like best.pt; 0: none."""
    eval_interval: int = 10_000
    """Steps between deterministic evaluations; 0 disables them."""
    eval_episodes: int = 10
    """Episodes per evaluation: reset(seed=eval_seed), then plain resets (as `evaluate`)."""
    eval_seed: int = 1_000_000
    """First seed of the fixed evaluation episodes (kept apart from training seeds)."""
    fall_reward: float | None = None
    """Training-only reward for a fall instead of the env's -100 (None keeps -100)."""
    reward_scale: float = 1.0
    """Training rewards (the fall's included, after fall_reward) are multiplied by this;
    evaluations score the env's own reward."""
    unfallen_replay: float = 1.0
    """The share of the episodes that did not fall (finished, or cut by the time limit) whose
    transitions go into the replay buffer; those of every fall do. Below 1 each episode waits
    for its end (a stop drops the ones under way). TD3-FORK's hardcore runs keep 1 in 5: the
    buffer holds more of what the walker still fails."""
    hardcore: bool = False
    """Evaluate on BipedalWalkerHardcore-v3 (the training env is the caller's)."""
    torch_threads: int = 1
    """Intra-op threads; 1 is fastest on a busy 2-core machine."""
    dataset: str | None = None
    """An npz of recorded transitions (`walker-ros bag export`) put in the replay buffer first."""
    offline_updates: int = 0
    """Gradient steps on the buffer before any env step (with `dataset`: offline training)."""
    init_policy: str | None = None
    """A TD3 policy file (best.pt, a snapshot, a shipped model) whose actor starts a fresh
    run, with no random first steps; the critics start untrained (see
    TD3Config.critic_warmup). Ignored when resuming."""
    conditions: dict[str, str] = dataclasses.field(default_factory=dict)
    """Real-robot conditions for evaluation ({name: 'value' or 'low..high'}, see
    walker_ros.robot.perturbations), as a curriculum ends: a terrain_difficulty, a
    training aid, evaluates on Gymnasium's terrain. The training env is the caller's."""
    curriculum_steps: int = 0
    """Envs with set_difficulty (PerturbedEnv) widen their conditions from nominal to full
    over this many steps (0: full from the start)."""
    curriculum_start: int = 0
    """Steps at the curriculum's start before its conditions widen (a walker learns to walk
    first, then under the robot's conditions)."""
    precision: str = "auto"
    """'auto': bf16 autocast where the CPU multiplies bf16 natively (AMX, AVX-512 BF16), else
    fp32 (and fp32 on a GPU); or 'fp32', 'bf16' (see hardware.choose_precision)."""
    compile: bool = False
    """True: TD3's updates run compiled (TD3.compile) where a C++ compiler is there; the first
    compiled updates take seconds (a cold cache: tens), and a stop meanwhile waits for them."""
    device: str = "auto"
    """Where the learner and its replay buffer live: 'auto' (CUDA when torch sees a GPU, else
    the CPU), 'cpu', 'cuda' or 'cuda:N'. Collection and evaluation stay on the CPU."""
    collect_in_worker: bool = True
    """With an env factory: a worker process steps the env while this one updates, and
    evaluations run in a third process (False: all in this process, as with Env objects)."""
    sync_interval: int = 50
    """Worker collection: env steps per chunk; the worker's actor is this many updates old."""
    target_return: float | None = None
    """Stop when an evaluation reaches this mean and a `target_episodes` check on
    `target_seed` confirms it (solved.pt, solved.json); None: train to total_steps."""
    target_episodes: int = 100
    """Episodes of the check that confirms target_return."""
    target_seed: int = 2_000_000
    """First seed of the confirming check (apart from the training and evaluation seeds)."""
    tensorboard_log: str | None = None
    """A folder for TensorBoard scalars of the episodes (return, length, steps/s, losses) and
    evaluations (mean, fall rate, ...); None: CSV only."""


def load_dataset(
    agent: TD3, path: str | Path, fall_reward: float | None = None, reward_scale: float = 1.0
) -> int:
    """Add an exported dataset's transitions to the replay buffer, their rewards as training
    sees them (TrainConfig.fall_reward, reward_scale); ModelError when unusable."""
    try:
        with np.load(path, allow_pickle=False) as data:
            columns = {k: data[k] for k in ("obs", "action", "reward", "next_obs", "terminated")}
    except (OSError, ValueError, KeyError) as err:
        raise ModelError(f"{path}: not a walker_ros dataset ({err})") from None
    n = len(columns["reward"])
    if columns["obs"].shape != (n, agent.obs_dim) or columns["action"].shape != (n, agent.act_dim):
        raise ModelError(f"{path}: dataset shapes do not match the learner")
    rewards = columns["reward"].astype(np.float64)
    if fall_reward is not None:
        rewards[columns["terminated"].astype(bool) & (rewards == FALL_REWARD)] = fall_reward
    rewards *= reward_scale
    agent.buffer.add_many(
        columns["obs"], columns["action"], rewards, columns["next_obs"], columns["terminated"]
    )
    return n


class _Evaluator:
    """Evaluations of actor snapshots, in order: in this process (each one done when
    submitted), or in a worker process so the learner goes on meanwhile."""

    def __init__(self, in_worker: bool):
        self.pending: list[dict] = []
        self.done: list[tuple[dict, dict]] = []
        self.worker = Worker("walker_ros-evaluator", _EvaluateRequests) if in_worker else None

    def submit(self, job: dict, act, episodes: int, seed: int, hardcore: bool, spans) -> None:
        """Evaluate `act` (picklable) for `episodes` from `seed`; `job` comes back with it."""
        if self.worker is None:
            self.done.append((job, _evaluate(act, episodes, seed, hardcore, spans)))
        else:
            self.worker.send((act, episodes, seed, hardcore, spans))
            self.pending.append(job)

    def ready(self, wait: bool = False) -> list[tuple[dict, dict]]:
        """The evaluations finished since the last call (all of them with `wait`)."""
        while self.pending and (wait or self.worker.poll()):
            self.done.append((self.pending.pop(0), self.worker.receive()))
        done, self.done = self.done, []
        return done

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()  # an evaluation in progress is not worth waiting for


class FallsFirst:
    """Each env's transitions held to its episode's end, then kept whole if it fell, else
    with probability `share` (TrainConfig.unfallen_replay)."""

    def __init__(self, share: float, seed: int, episode: int):
        self.share = share
        self.rng = np.random.default_rng([seed, episode, 1])
        self.held: dict[int, list[tuple]] = {}  # env: its episode's transitions so far

    def kept(self, columns: tuple[np.ndarray, ...], env_ids, outcomes) -> list[tuple]:
        """The columns (obs, actions, rewards, next_obs, terminated) of the episodes kept
        among those the chunk ended, each episode's transitions in order."""
        kept = []
        for row, (env, outcome) in enumerate(zip(env_ids, outcomes)):
            self.held.setdefault(int(env), []).append(tuple(c[row] for c in columns))
            if not outcome:
                continue
            episode = self.held.pop(int(env))
            if outcome == "fell" or self.rng.random() < self.share:
                kept.append(tuple(np.stack(c) for c in zip(*episode)))
        return kept


def _evaluate(act, episodes: int, seed: int, hardcore: bool, spans: dict) -> dict:
    conditions = Conditions.parse(spans)
    return evaluate(act, episodes, seed, hardcore, conditions=conditions).summary()


class _EvaluateRequests:
    """The evaluator process's side: answers each request with its summary."""

    def __call__(self, request: tuple) -> dict:
        return _evaluate(*request)


# Each episode's mean losses over the updates since the one before (nan: none yet).
TD3_EPISODE_FIELDS = (*EPISODE_FIELDS, "critic_loss", "actor_loss")


def _mean(losses: list[torch.Tensor]) -> float:
    return torch.stack(losses).mean().item() if losses else float("nan")


def _crossed(before: int, after: int, interval: int) -> bool:
    """Whether (before, after] holds a multiple of interval (0: never)."""
    return bool(interval) and before // interval != after // interval


def train_td3(
    env: gym.Env | list[gym.Env] | Callable[[], gym.Env],
    cfg: TrainConfig,
    agent_cfg: TD3Config | None = None,
    log: Callable[[str], None] = print,
    on_episode: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    on_eval: Callable[[dict], None] | None = None,
) -> TD3:
    """Train until cfg.total_steps, cfg.target_return or should_stop(), resuming from
    out_dir/checkpoint.pt; one update per env transition. An env that cannot go on
    (EnvUnavailable) ends the run too: the checkpoint is written, then the error raised.

    `env` is an Env, a list of Envs stepped in turn (one transition from each per round, as a
    vector env), or a picklable factory of Envs such as EnvSpec: with cfg.collect_in_worker a
    worker process steps that env while this one updates, and another runs the evaluations.
    `on_eval(row)` gets each evaluation's evals.csv row.
    """
    run = _TD3Run(env, cfg, agent_cfg, log, on_episode, on_eval)
    try:
        run.learn(should_stop)
    finally:
        run.close()
    return run.finish()


class _TD3Run:
    """One call of train_td3: the learner, its logs and the processes that serve it."""

    def __init__(self, env, cfg: TrainConfig, agent_cfg, log, on_episode, on_eval=None):
        torch.set_num_threads(cfg.torch_threads)
        torch.set_flush_denormal(True)  # subnormal Adam state is slow on CPU
        self.cfg, self.log, self.on_episode, self.on_eval = cfg, log, on_episode, on_eval
        self.out = Path(cfg.out_dir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.checkpoint = self.out / "checkpoint.pt"
        self.device = choose_device(cfg.device)
        if self.device.type == "cuda" and cfg.precision == "auto":
            precision, reason = "fp32", "fp32: auto takes bf16 only on CPUs with native bf16"
        else:
            precision = choose_precision(cfg.precision)
            reason = precision_reason(precision)
        agent_cfg = dataclasses.replace(agent_cfg or TD3Config(), bf16=precision == "bf16")
        log(f"precision {precision} on {device_name(self.device)} ({reason})")
        self.in_worker = callable(env) and cfg.collect_in_worker
        envs = None
        if not self.in_worker:
            envs = [env()] if callable(env) else env if isinstance(env, list) else [env]
        probe = env() if self.in_worker else envs[0]
        obs_dim, act_dim = probe.observation_space.shape[0], probe.action_space.shape[0]
        agent_cfg = dataclasses.replace(
            agent_cfg, action_repeat=repeat_of(probe), memory=memory_of(probe)
        )
        if self.in_worker:
            probe.close()
        self.agent = TD3(obs_dim, act_dim, agent_cfg, cfg.seed, self.device)
        self.step, self.episode, self.updates_done = self._resume_or_start()
        self.compiled, reason = choose_compile(cfg.compile)
        if self.compiled:
            self.agent.compile()
        log(f"updates {reason}")
        self.precision = precision
        self._write_config()
        self.scalars = Scalars(cfg.tensorboard_log) if cfg.tensorboard_log else None
        self.episodes_log = CsvLog(self.out / "episodes.csv", TD3_EPISODE_FIELDS, self.scalars)
        self.evals_log = CsvLog(self.out / "evals.csv", EVAL_FIELDS, self.scalars)
        evals = read_csv(self.out / "evals.csv")
        self.best_mean = max((float(r["mean"]) for r in evals), default=-np.inf)
        self.start_time, self.start_step = time.perf_counter(), self.step
        exploration = Exploration(
            self.agent.act_dim,
            self.agent.config.exploration_noise,
            0 if cfg.init_policy else self.agent.config.learning_starts,  # random steps
            cfg.curriculum_steps,
            cfg.curriculum_start,
        )
        if self.in_worker:
            self.collector = WorkerCollector(env, 1, exploration, cfg.seed, self.step, self.episode)
            self.chunk_steps = cfg.sync_interval
        else:
            self.collector = InlineCollector(envs, exploration, cfg.seed, self.step, self.episode)
            self.chunk_steps = len(envs)
        self.evaluator = _Evaluator(self.in_worker and cfg.eval_interval > 0)
        self.falls_first = None
        if cfg.unfallen_replay < 1.0:
            self.falls_first = FallsFirst(cfg.unfallen_replay, cfg.seed, self.episode)
        # Evaluations run the conditions as a curriculum ends: a terrain_difficulty at nominal.
        self.spans = {n: v for n, v in cfg.conditions.items() if n not in EASING_CONDITIONS}
        self.solved = (self.out / "solved.json").exists()
        self.lost: EnvUnavailable | None = None
        self.losses: dict[str, list[torch.Tensor]] = {"critic_loss": [], "actor_loss": []}
        # On a terminal only (disable=None): steps/s, elapsed, remaining, the last evaluation.
        self.bar = tqdm(
            total=cfg.total_steps, initial=self.step, unit="step", disable=None, file=sys.stderr
        )

    def _resume_or_start(self) -> tuple[int, int, int]:
        """(step, episode, updates done): from the checkpoint, or a fresh run's start (an
        initial actor, a dataset and its offline updates)."""
        cfg, agent = self.cfg, self.agent
        if self.checkpoint.exists():
            state = load_tensors(self.checkpoint)
            try:
                agent.load_training_state(state["agent"])
            except ModelError as err:
                raise ModelError(f"{self.checkpoint}: {err}") from None
            step, episode = int(state["step"]), int(state["episode"])
            done = int(state.get("updates_done", max(0, step - agent.config.learning_starts)))
            self.wall_before = wall_s_before(state, self.out / "episodes.csv")
            self.log(f"resumed from {self.checkpoint} at step {step}, episode {episode}")
            return step, episode, done
        self.wall_before = wall_s_before(None, self.out / "episodes.csv")
        if cfg.init_policy:
            agent.start_from(TD3.load_policy(cfg.init_policy), cfg.init_policy)
            self.log(f"actor starts from {cfg.init_policy}")
        if cfg.dataset:
            n = load_dataset(agent, cfg.dataset, cfg.fall_reward, cfg.reward_scale)
            self.log(f"replay buffer starts with {n} transitions from {cfg.dataset}")
            for _ in range(cfg.offline_updates):
                agent.update()
        return 0, 0, 0

    def _write_config(self) -> None:
        record = {
            "train": dataclasses.asdict(self.cfg),
            "td3": dataclasses.asdict(self.agent.config),
            "precision": self.precision,
            "compiled": self.compiled,
            "device": str(self.device),
            "device_name": device_name(self.device),
            "cpu": cpu_name(),
        }
        (self.out / "config.json").write_text(json.dumps(record, indent=2))

    def learn(self, should_stop: Callable[[], bool]) -> None:
        """Collect chunks and learn from them until the run ends (see train_td3)."""
        cfg = self.cfg
        if self.step < cfg.total_steps and not self.solved:
            self._request_chunk()
        while self.step < cfg.total_steps and not self.solved:
            self._update_to(self.step)  # in the worker mode these overlap the collection
            try:
                chunk = self.collector.result(should_stop)
            except EnvUnavailable as err:
                self.log(f"step {self.step}: {err}; training ends with a checkpoint")
                self.lost = err
                break
            if chunk is None:  # a stop while the envs were still collecting
                break
            before = self.step
            self._add(chunk)
            stopping = should_stop()
            if self.step < cfg.total_steps and not stopping:
                self._request_chunk()
            self._log_episodes(chunk.episodes)
            self._evaluate_and_keep(before, stopping)
            if stopping:
                break
        if self.step >= cfg.total_steps:
            self._update_to(self.step)
            while finished := self.evaluator.ready(wait=True):  # a check can follow an eval
                for job, summary in finished:
                    self._on_evaluated(job, summary)

    def _update_to(self, step: int) -> None:
        """One update per transition collected past learning_starts (once the buffer holds any:
        unfallen_replay holds each episode to its end)."""
        if self.agent.buffer.size == 0:
            return
        for _ in range(max(0, step - self.agent.config.learning_starts) - self.updates_done):
            for name, value in self._update().items():
                self.losses[name].append(value)
            self.updates_done += 1

    def _update(self) -> dict:
        """One update. Compiled, a graph compiles the first time it runs; where that fails
        the run goes on eager (and the update is done again, eager)."""
        if not self.compiled:
            return self.agent.update()
        try:
            return self.agent.update()
        except Exception as err:  # torch.compile raises many kinds (no compiler, a bug)
            lines = str(err).strip().splitlines() or [""]
            self.log(f"compiling failed ({type(err).__name__}: {lines[0]}): updates eager")
            self.compiled = False
            self._write_config()  # the run record says how it learns
            self.agent.eager()
            return self.agent.update()

    def _request_chunk(self) -> None:
        # The collector's envs already append the command history to the observation; inline,
        # the live networks act.
        actor = numpy_actor(self.agent.actor) if self.in_worker else self.agent.predict
        self.collector.request(actor, min(self.chunk_steps, self.cfg.total_steps - self.step))

    def _add(self, chunk) -> None:
        """The chunk's transitions into the buffer, the fall reward replaced for training."""
        rewards = np.asarray(chunk.rewards, dtype=np.float64)
        if self.cfg.fall_reward is not None:
            fell = np.asarray(chunk.outcomes) == "fell"
            rewards[fell] += self.cfg.fall_reward - FALL_REWARD  # only the fall's part changes
        rewards *= self.cfg.reward_scale
        columns = (chunk.obs, chunk.actions, rewards, chunk.next_obs, chunk.terminated)
        if self.falls_first is None:
            self.agent.buffer.add_many(*columns)
        else:
            for episode in self.falls_first.kept(columns, chunk.env_ids, chunk.outcomes):
                self.agent.buffer.add_many(*episode)
        self.step += len(chunk)

    def _wall_s(self) -> float:
        """Seconds of training, this run's earlier processes included."""
        return round(self.wall_before + time.perf_counter() - self.start_time, 1)

    def _log_episodes(self, episodes: list[dict]) -> None:
        wall = time.perf_counter() - self.start_time  # this process's, for its speed
        for row in episodes:
            row |= {
                "wall_s": round(self.wall_before + wall, 1),
                "steps_per_s": round((self.step - self.start_step) / max(wall, 1e-9), 1),
                **{k: round(_mean(v), 5) for k, v in self.losses.items()},
            }
            self.losses = {k: [] for k in self.losses}
            self.episodes_log.write(row)
            if self.on_episode is not None:
                self.on_episode(row)
            self.episode = row["episode"] + 1
        self.bar.update(self.step - self.bar.n)

    def _evaluate_and_keep(self, before: int, stopping: bool) -> None:
        """What falls due between step `before` and now: an evaluation, the finished ones
        (not while stopping), a checkpoint, snapshots."""
        cfg, step = self.cfg, self.step
        if _crossed(before, step, cfg.eval_interval):
            act = self._snapshot()
            job = {
                "kind": "eval",
                "step": step,
                "episode": self.episode,
                "wall_s": self._wall_s(),
                "policy": self.agent.policy_state(),
                "act": act,
            }
            self.evaluator.submit(
                job, act, cfg.eval_episodes, cfg.eval_seed, cfg.hardcore, self.spans
            )
        for job, summary in [] if stopping else self.evaluator.ready():
            self._on_evaluated(job, summary)
        if _crossed(before, step, cfg.checkpoint_interval):
            self._save_checkpoint()
        if _crossed(before, step, cfg.snapshot_interval):
            (self.out / "snapshots").mkdir(exist_ok=True)
            record = {
                "env_steps": step * self.agent.config.action_repeat,
                "decisions": step,
                "wall_s": self._wall_s(),
            }
            for name, target in (("actor", False), ("target", True)):
                state = self.agent.policy_state(target) | {"record": record}
                save_policy(state, self.out / f"snapshots/{name}_{step:07d}.pt")

    def _snapshot(self):
        """The actor as it is now, as deployed: on a plain env (it keeps its own inputs)."""
        return deployed(self.agent)  # in numpy: fast at batch size 1, and picklable

    def _on_evaluated(self, job: dict, summary: dict) -> None:
        cfg = self.cfg
        if job["kind"] == "target":
            self.log(
                f"step {job['step']}: {summary['episodes']}-episode check {summary['mean']:.1f}"
            )
            if summary["mean"] >= cfg.target_return and not self.solved:
                self.solved = True
                save_policy(job["policy"], self.out / "solved.pt")
                record = {k: job[k] for k in ("step", "episode", "wall_s")}
                record |= {k: v for k, v in summary.items() if k != "returns"}
                record["checked_wall_s"] = self._wall_s()
                (self.out / "solved.json").write_text(json.dumps(record, indent=2))
            return
        row = {k: job[k] for k in ("step", "episode", "wall_s")}
        row |= summary_row(summary)
        self.evals_log.write(row)
        self.log(f"step {job['step']}: eval mean {summary['mean']:.1f} +- {summary['std']:.1f}")
        self.bar.set_postfix_str(f"eval {summary['mean']:.1f}")
        if summary["mean"] > self.best_mean:
            self.best_mean = summary["mean"]
            save_policy(job["policy"], self.out / "best.pt")
        if self.on_eval is not None:
            self.on_eval(row)
        if (
            cfg.target_return is not None
            and summary["mean"] >= cfg.target_return
            and not self.solved
        ):
            check = {**job, "kind": "target"}
            self.evaluator.submit(
                check, job["act"], cfg.target_episodes, cfg.target_seed, cfg.hardcore, self.spans
            )

    def _save_checkpoint(self) -> None:
        # Between chunks; an episode in progress is not replayed on resume.
        state = {"agent": self.agent.training_state(), "step": self.step, "episode": self.episode}
        state |= {"updates_done": self.updates_done, "wall_s": self._wall_s()}
        save_tensors(state, self.checkpoint)

    def close(self) -> None:
        self.collector.close()
        self.evaluator.close()
        self.bar.close()
        if self.scalars is not None:
            self.scalars.close()

    def finish(self) -> TD3:
        """The checkpoint (and final.pt when the run is over), the logs closed; a lost env is
        raised now."""
        self._save_checkpoint()
        if self.step >= self.cfg.total_steps or self.solved:
            save_policy(self.agent.policy_state(), self.out / "final.pt")
        self.episodes_log.close()
        self.evals_log.close()
        if self.lost is not None:
            raise self.lost
        return self.agent
