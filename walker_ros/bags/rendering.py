"""An episode of a bag replayed in the env and drawn as an animated GIF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from walker_ros.bags.common import OUTCOME_TERMINATES, BagError, new_file
from walker_ros.bags.dataset import episodes, transitions

REWARD_ATOL = 1e-6  # a replayed reward further than this from the recorded one: not the same run


def render_bag_episode(
    path: str | Path,
    out: str | Path,
    episode: int = 0,
    every: int = 2,
    scale: float = 0.5,
    namespace: str | None = None,
    mode: str = "lockstep",
    overwrite: bool = False,
) -> int:
    """Episode `episode` of the bag as an animated GIF drawn by the env's own renderer (see
    `render.render_episode` for `every` and `scale`); the frame count, `render.frame_count`
    of the episode's steps.

    The recorded actions are replayed in a fresh env from `reset(seed=seed)`. The sim builds a
    fresh env only when it (re)seeds; its later episodes continue the RNG and Box2D's world, so
    every episode since then is replayed first, and each replayed reward must equal the
    recorded one. Reseeds the episode messages do not show (the seed set to the same value, a
    changed `hardcore`) are found by the replay: an episode that diverges in the continued env
    is retried in a fresh one (the hardcore setting so far, then the other).
    """
    from walker_ros.robot import render
    from walker_ros.robot.walker_env import FPS, make_env

    if every < 1 or not 0 < scale <= 1:
        raise BagError(f"need every >= 1 and 0 < scale <= 1, got every={every}, scale={scale}")
    target = new_file(out, ".gif", overwrite)
    report = episodes(path, namespace)
    rows = report.rows
    position = next((i for i, r in enumerate(rows) if r.index == episode), None)
    if position is None:
        indexes = [r.index for r in rows]
        raise BagError(f"no episode {episode} in {path} (episodes: {indexes})")
    first = position  # back to the sim's last visible (re)seed: index 0 or another seed
    while (
        first > 0
        and rows[first - 1].index == rows[first].index - 1
        and rows[first - 1].seed == rows[first].seed
    ):
        first -= 1
    data = transitions(path, report.namespace, mode)
    actions, rewards = {}, {}
    for m in range(first, position + 1):
        row = rows[m]
        steps = (data.stamp > row.start_ns) & (data.stamp <= row.end_ns)
        if steps.sum() != row.steps:
            raise BagError(
                f"episode {row.index} has {steps.sum()} of its {row.steps} steps in {path} "
                "(messages missing): it cannot be replayed"
            )
        actions[m], rewards[m] = data.action[steps], data.reward[steps]

    def replay(env, m: int, fresh: bool, frames: list | None = None) -> str | None:
        """Episode m in `env` (reseeded if `fresh`): None, or how it differs from the bag."""
        row = rows[m]
        env.reset(seed=row.seed if fresh else None)
        got, *ends = render.play(env, actions[m], every, scale, frames)
        return _divergence(got, rewards[m], tuple(ends), row.outcome)

    # Without drawing: where the sim built a fresh env (and whether hardcore).
    starts: dict[int, bool] = {}
    env, hardcore = None, False
    try:
        for m in range(first, position + 1):
            failure = None if env is None else replay(env, m, fresh=False)
            if env is not None and failure is None:
                continue
            for candidate in (hardcore, not hardcore):
                if env is not None:
                    env.close()
                env = make_env(candidate)
                problem = replay(env, m, fresh=True)
                if problem is None:
                    starts[m], hardcore = candidate, candidate
                    break
                failure = failure or problem
            else:
                raise BagError(
                    f"episode {rows[m].index} of {path} does not replay: {failure} (the bag must "
                    f"hold every episode since the sim was seeded, and the sim run in {mode} mode)"
                )
    finally:
        if env is not None:
            env.close()

    # Again from the last fresh env, drawing the chosen episode only.
    start = max(starts)
    frames: list = []
    env = make_env(starts[start], render_mode="rgb_array")
    try:
        for m in range(start, position + 1):
            failure = replay(env, m, m == start, frames if m == position else None)
            if failure is not None:  # drawing changed the physics: never seen
                raise BagError(f"episode {rows[m].index} replays differently when drawn: {failure}")
    finally:
        env.close()
    render.save_gif(frames, target, every, FPS)
    return len(frames)


def _divergence(
    got: list[float], recorded: np.ndarray, ends: tuple[bool, bool], outcome: str
) -> str | None:
    """None if a replay reproduces an episode of the bag, else how it differs (for a message)."""
    for step, (mine, theirs) in enumerate(zip(got, recorded), 1):
        if abs(mine - theirs) > REWARD_ATOL:
            return f"step {step} gives reward {mine:.6f}, the bag {theirs:.6f}"
    if len(got) < len(recorded):
        return f"it ends after {len(got)} of its {len(recorded)} steps"
    if ends != OUTCOME_TERMINATES.get(outcome, (False, False)):
        return f"it does not end as the bag's ({outcome})"
    return None
