"""A bag's returns per episode and one episode's joint angles, as a PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from walker_ros.bags.common import BagError, new_file
from walker_ros.bags.dataset import episodes
from walker_ros.bags.reading import Reader


def plot(
    path: str | Path,
    out_png: str | Path,
    episode: int | None = None,
    namespace: str | None = None,
    overwrite: bool = False,
) -> Path:
    """Returns per episode, and the joint angles over one episode (default: the last one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from walker_ros import contract

    target = new_file(out_png, ".png", overwrite)
    report = episodes(path, namespace)
    if not report.rows:
        raise BagError(f"{path} holds no finished episode to plot")
    if episode is None:
        row = report.rows[-1]
    else:
        row = next((r for r in report.rows if r.index == episode), None)
        if row is None:
            indexes = [r.index for r in report.rows]
            raise BagError(f"no episode {episode} in {path} (episodes: {indexes})")
    stamps, positions = [], []
    with Reader(path, report.namespace) as reader:
        for _, _, msg in reader.messages([contract.JOINT_STATES]):
            t = contract.stamp_ns(msg.header.stamp)
            if row.start_ns <= t <= row.end_ns and (not stamps or t > stamps[-1]):
                by_name = dict(zip(msg.name, msg.position))
                stamps.append(t)
                positions.append([by_name[n] for n in contract.JOINT_NAMES])

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), constrained_layout=True)
    colors = {"fell": "tab:red", "finished": "tab:green", "time_limit": "tab:blue"}
    top.plot([r.index for r in report.rows], report.returns, color="0.6", lw=1)
    for outcome in sorted(report.outcomes):
        picked = [r for r in report.rows if r.outcome == outcome]
        top.scatter(
            [r.index for r in picked],
            [r.episode_return for r in picked],
            label=outcome,
            color=colors.get(outcome, "tab:gray"),
            zorder=3,
        )
    top.set(xlabel="episode", ylabel="return", title=f"Returns ({report.namespace or '/'})")
    top.xaxis.set_major_locator(MaxNLocator(integer=True))
    top.legend()
    seconds = (np.array(stamps, dtype=np.int64) - row.start_ns) / 1e9
    angles = np.array(positions).reshape(-1, len(contract.JOINT_NAMES))
    for i, name in enumerate(contract.JOINT_NAMES):
        bottom.plot(seconds, angles[:, i], label=name)
    bottom.set(
        xlabel="time in episode (s)",
        ylabel="joint angle (rad)",
        title=f"Episode {row.index}: {row.steps} steps, return {row.episode_return:.1f}, "
        f"{row.outcome}",
    )
    bottom.legend(ncol=4)
    fig.savefig(target, dpi=100)
    plt.close(fig)
    return target
