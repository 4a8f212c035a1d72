"""Episodes and transitions rebuilt from a bag, and their export as a dataset."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from walker_ros.bags.common import OUTCOME_TERMINATES, STEP_NS, BagError, new_file
from walker_ros.bags.reading import Reader


@dataclass(frozen=True)
class EpisodeRow:
    index: int
    seed: int
    steps: int
    episode_return: float
    outcome: str
    end_ns: int  # header stamp of the episode's last step

    @property
    def start_ns(self) -> int:
        """Stamp of the episode's reset observation."""
        return self.end_ns - self.steps * STEP_NS


@dataclass(frozen=True)
class EpisodeReport:
    namespace: str
    rows: tuple[EpisodeRow, ...]

    @property
    def returns(self) -> np.ndarray:
        return np.array([r.episode_return for r in self.rows], dtype=np.float64)

    @property
    def outcomes(self) -> Counter:
        return Counter(r.outcome for r in self.rows)

    @property
    def steps(self) -> int:
        return sum(r.steps for r in self.rows)


def episodes(path: str | Path, namespace: str | None = None) -> EpisodeReport:
    """One row per `episode` message (decoded like `contract.episode_summary`)."""
    from walker_ros import contract

    rows = []
    with Reader(path, namespace) as reader:
        for _, _, msg in reader.messages([contract.EPISODE]):
            summary = contract.episode_summary(msg)
            rows.append(
                EpisodeRow(
                    summary.index,
                    summary.seed,
                    summary.steps,
                    summary.episode_return,
                    summary.outcome,
                    contract.stamp_ns(msg.header.stamp),
                )
            )
        return EpisodeReport(reader.namespace, tuple(rows))


def format_episodes(report: EpisodeReport) -> str:
    lines = [f"{'episode':>7} {'seed':>6} {'steps':>6} {'return':>10}  outcome"]
    lines += [
        f"{r.index:>7} {r.seed:>6} {r.steps:>6} {r.episode_return:>10.2f}  {r.outcome}"
        for r in report.rows
    ]
    if report.rows:
        returns = report.returns
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(report.outcomes.items()))
        lines.append(
            f"{len(report.rows)} episodes, {report.steps} steps: return mean "
            f"{returns.mean():.2f}, std {returns.std():.2f}, min {returns.min():.2f}, "
            f"max {returns.max():.2f}; {outcomes}"
        )
    else:
        lines.append("0 episodes")
    return "\n".join(lines) + "\n"


@dataclass
class Transitions:
    """(obs, action, reward, next_obs, terminated, truncated) as the env saw them; `stamp` is
    next_obs's header stamp. `skipped` counts steps that could not be rebuilt (a message
    missing from the bag, no command seen yet)."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    stamp: np.ndarray
    skipped: int = 0
    ARRAYS: ClassVar[tuple[str, ...]] = (
        "obs",
        "action",
        "reward",
        "next_obs",
        "terminated",
        "truncated",
        "stamp",
    )

    def __len__(self) -> int:
        return len(self.reward)

    def save(self, out: str | Path) -> None:
        np.savez(out, **{name: getattr(self, name) for name in self.ARRAYS})


MODES = ("lockstep", "realtime")


@dataclass
class _Observation:
    stamp: int
    obs: np.ndarray
    position: int  # in bag order
    latest: np.ndarray | None  # the last command before it (what realtime mode holds)
    reward: float | None = None  # None: a reset observation (or the first in the bag)
    answer: np.ndarray | None = None  # lockstep: the first command after it


def transitions(
    path: str | Path, namespace: str | None = None, mode: str = "lockstep"
) -> Transitions:
    """Rebuild the env's transitions from the sensor, command, reward and episode topics.

    Sensors pair by header stamp (the first complete set wins: lockstep resends repeat a
    stamp). In bag order a reward belongs to the observation just before it; an observation
    with no reward is a reset observation, which ends no transition. The `episode` message at
    a stamp ends the episode there: fell/finished -> terminated, time_limit -> truncated,
    reset -> neither.

    Actions, `mode` lockstep: every observation is answered by one command, the first after it
    in bag order, and that command drives the step from it (the answer to an episode's last
    observation starts the next episode instead). `mode` realtime: the sim holds the last command,
    so the action is the latest command before the observation (its command timeout, zero
    effort after silence, is not in the bag).
    """
    from walker_ros import contract

    if mode not in MODES:
        raise BagError(f"mode must be one of {MODES}, got {mode!r}")
    fields = ("joint_states", "imu", "twist", "scan", "contact_1", "contact_2")
    sensors = dict(
        zip(
            (
                contract.JOINT_STATES,
                contract.IMU,
                contract.TWIST,
                contract.SCAN,
                *contract.CONTACTS,
            ),
            fields,
        )
    )
    pending: dict[int, dict[str, Any]] = {}
    observations: list[_Observation] = []
    ends: dict[int, str] = {}
    last_done, latest = -1, None
    topics = [*sensors, contract.COMMANDS, contract.REWARD, contract.EPISODE]
    with Reader(path, namespace) as reader:
        for position, (topic, _, msg) in enumerate(reader.messages(topics)):
            if topic in sensors:
                t = contract.stamp_ns(msg.header.stamp)
                if t == last_done:
                    continue  # a resend of the observation we have: the sim's last
                # Any other stamp starts a new observation, even one before the last: a sim
                # started again, or another one's message, costs only the steps it cuts.
                slots = pending.setdefault(t, {})
                slots[sensors[topic]] = msg
                if len(slots) == len(fields):
                    for old in [k for k in pending if k <= t]:
                        del pending[old]
                    msgs = contract.SensorMessages(
                        *(slots[f] for f in fields[:4]), (slots["contact_1"], slots["contact_2"])
                    )
                    obs = contract.to_observation(msgs)
                    observations.append(_Observation(t, obs, position, latest))
                    last_done = t
            elif topic == contract.COMMANDS:
                try:
                    action = contract.effort_to_action(msg.data)[0]
                except contract.CommandError:
                    continue  # the sim rejected it too
                latest = action
                if observations and observations[-1].answer is None:
                    observations[-1].answer = action
            elif topic == contract.REWARD:
                if observations and observations[-1].reward is None:
                    observations[-1].reward = float(msg.data)
            else:
                ends[contract.stamp_ns(msg.header.stamp)] = contract.episode_summary(msg).outcome

    rows, skipped = [], 0
    for before, after in pairwise(observations):
        if after.reward is None:
            continue  # a reset: no transition leads to it
        action = before.answer if mode == "lockstep" else after.latest
        if after.stamp - before.stamp != STEP_NS or action is None:
            skipped += 1
            continue
        terminated, truncated = OUTCOME_TERMINATES.get(ends.get(after.stamp, ""), (False, False))
        rows.append(
            (before.obs, action, after.reward, after.obs, terminated, truncated, after.stamp)
        )
    n = len(rows)
    columns = list(zip(*rows)) if rows else [[]] * 7
    return Transitions(
        obs=np.array(columns[0], dtype=np.float32).reshape(n, contract.OBS_DIM),
        action=np.array(columns[1], dtype=np.float32).reshape(n, contract.ACT_DIM),
        reward=np.array(columns[2], dtype=np.float64),
        next_obs=np.array(columns[3], dtype=np.float32).reshape(n, contract.OBS_DIM),
        terminated=np.array(columns[4], dtype=bool),
        truncated=np.array(columns[5], dtype=bool),
        stamp=np.array(columns[6], dtype=np.int64),
        skipped=skipped,
    )


def export(
    path: str | Path,
    out_npz: str | Path,
    namespace: str | None = None,
    mode: str = "lockstep",
    overwrite: bool = False,
) -> tuple[Path, Transitions]:
    """Save `transitions(path)` with np.savez (plain arrays, loadable without pickle)."""
    target = new_file(out_npz, ".npz", overwrite)
    result = transitions(path, namespace, mode)
    result.save(target)
    return target, result
