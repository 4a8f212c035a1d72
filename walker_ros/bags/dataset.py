"""Episodes and transitions rebuilt from a bag, and their export as a dataset."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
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
RECENT = 3  # windows a sensor message may still join: a resend, or a neighbour's late message
REACH = 500  # steps a topic may fall behind (or run ahead) in the bag: runs of 21 were seen


@dataclass
class _Window:
    """The bag's messages from an observation's first sensor message to the next one's."""

    stamp: int
    slots: dict[str, Any] = field(default_factory=dict)
    obs: np.ndarray | None = None  # once its six messages are in
    latest: np.ndarray | None = None  # the last command before it was complete (realtime)
    applied: np.ndarray | None = None  # the efforts the sim stepped with from it
    rewards: list[float] = field(default_factory=list)
    answers: list[np.ndarray] = field(default_factory=list)


def _recent(windows: list[_Window], stamp: int) -> _Window | None:
    """The window of `stamp` among the last RECENT, if any."""
    return next((w for w in windows[-RECENT:] if w.stamp == stamp), None)


def _settle(windows: list[_Window], items: str, takes) -> None:
    """Give each window that `takes` them one of `items`, as the sim published them: one a
    step, in order per topic. The recorder hears the topics in its own order, so a topic that
    fell behind puts each step's item in the next step's window, until a window holds two;
    that surplus then goes back along the run to the nearest window left without one (or,
    an item heard early, forward). A window with none and no surplus near: the item is lost."""
    buckets = [getattr(w, items) for w in windows]
    for i, window in enumerate(windows):
        while len(buckets[i]) > (1 if takes(window) else 0):
            chain = _chain_to_empty(windows, buckets, takes, i, -1) or _chain_to_empty(
                windows, buckets, takes, i, +1
            )
            if not chain:
                break
            for k, nxt in pairwise(chain):  # each one's neighbour item moves into it
                if nxt > k:
                    buckets[k].append(buckets[nxt].pop(0))
                else:
                    buckets[k].insert(0, buckets[nxt].pop())


def _chain_to_empty(windows, buckets, takes, i: int, direction: int) -> list[int]:
    """The nearest window that takes an item and has none (within REACH consecutive steps of
    window `i`, in `direction`), then those between that take one, then `i`; [] if none."""
    chain, k = [], i
    for _ in range(REACH):
        j = k + direction
        if not 0 <= j < len(windows) or abs(windows[j].stamp - windows[k].stamp) != STEP_NS:
            return []
        k = j
        if takes(windows[k]):
            chain.append(k)
            if not buckets[k]:
                return [*reversed(chain), i]
    return []


def transitions(
    path: str | Path, namespace: str | None = None, mode: str = "lockstep"
) -> Transitions:
    """Rebuild the env's transitions from the sensor, applied-effort, reward and episode topics.

    Sensors pair by header stamp (the first complete set wins: lockstep resends repeat a
    stamp), and so does the action: `effort_controller/applied` carries the efforts the sim
    stepped with from each observation. A step's reward belongs to the bag's window of that
    step's observation: from its first sensor message to the next observation's. The recorder
    hears topics in its own order, so one that landed windows late (or early) goes back to the
    nearest window left without one (the sim publishes one a step, in order). The `episode`
    message at a stamp ends the episode there: fell/finished -> terminated, time_limit ->
    truncated, reset -> neither; the observation after it, and a sim's first (step 1), is a
    reset observation, which has no reward and ends no transition (so does any observation
    without a reward).

    A bag without applied efforts (recorded before the sim sent them, or without the topic)
    pairs the unstamped commands by the same windows. `mode` lockstep: every observation is
    answered by one command, and that command drives the step from it (the answer to an
    episode's last observation starts the next episode instead). `mode` realtime: the sim
    holds the last command, so the action is the latest command before the observation (its
    command timeout, zero effort after silence, is not in such a bag).
    """
    from walker_ros import contract

    if mode not in MODES:
        raise BagError(f"mode must be one of {MODES}, got {mode!r}")
    fields = [f for f, _, _ in contract.SENSOR_TOPICS]
    sensors = {topic: f for f, _, topic in contract.SENSOR_TOPICS}
    windows: list[_Window] = []
    ends: dict[int, str] = {}
    early: dict[int, np.ndarray] = {}  # applied efforts heard before their observation
    latest = None
    topics = [*sensors, contract.COMMANDS, contract.APPLIED, contract.REWARD, contract.EPISODE]
    with Reader(path, namespace) as reader:
        for topic, _, msg in reader.messages(topics):
            if topic in sensors:
                t = contract.stamp_ns(msg.header.stamp)
                # A stamp not among the last few starts a window, even one before the last: a
                # sim started again, or another one's message, costs only the steps it cuts.
                window = _recent(windows, t)
                if window is None:
                    window = _Window(t, applied=early.pop(t, None))
                    windows.append(window)
                if window.obs is None:
                    window.slots.setdefault(sensors[topic], msg)
                    if len(window.slots) == len(fields):
                        slots = window.slots
                        msgs = contract.SensorMessages(
                            *(slots[f] for f in fields[:4]),
                            (slots["contact_1"], slots["contact_2"]),
                        )
                        window.obs, window.latest, window.slots = (
                            contract.to_observation(msgs),
                            latest,
                            {},
                        )
            elif topic == contract.COMMANDS:
                try:
                    latest = contract.effort_to_action(msg.data)[0]
                except contract.CommandError:
                    continue  # the sim rejected it too
                if windows:
                    windows[-1].answers.append(latest)
            elif topic == contract.APPLIED:
                t = contract.stamp_ns(msg.header.stamp)
                try:
                    applied = contract.effort_to_action(msg.effort)[0]
                except contract.CommandError:
                    continue  # not the sim's
                window = _recent(windows, t)
                if window is None:
                    early[t] = applied
                else:
                    window.applied = applied
            elif topic == contract.REWARD:
                if windows:
                    windows[-1].rewards.append(float(msg.data))
            else:
                ends[contract.stamp_ns(msg.header.stamp)] = contract.episode_summary(msg).outcome

    resets = {STEP_NS} | {end + STEP_NS for end in ends}  # a sim's clock starts at step 1
    _settle(windows, "rewards", lambda w: w.stamp not in resets)
    stamped = any(w.applied is not None for w in windows)
    if not stamped:
        _settle(windows, "answers", lambda w: True)
    rows, skipped = [], 0
    for before, after in pairwise(windows):
        if not after.rewards:
            continue  # a reset: no transition leads to it
        if stamped:
            action = before.applied
        elif mode == "lockstep":
            # Two answers nobody else lacks: a first command held until every reader had the
            # first observation, then replaced (the sim applies the last one).
            action = before.answers[-1] if before.answers else None
        else:
            action = after.latest
        if (
            after.stamp - before.stamp != STEP_NS
            or before.obs is None
            or after.obs is None
            or len(after.rewards) > 1
            or action is None
        ):
            skipped += 1
            continue
        terminated, truncated = OUTCOME_TERMINATES.get(ends.get(after.stamp, ""), (False, False))
        rows.append(
            (before.obs, action, after.rewards[0], after.obs, terminated, truncated, after.stamp)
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
