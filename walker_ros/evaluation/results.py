"""What an evaluation gives, in process or through the nodes (walker_ros.testing.harness)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Evaluation:
    """Per-episode results and their summary."""

    returns: list[float] = field(default_factory=list)
    outcomes: list[str] = field(default_factory=list)
    steps: list[int] = field(default_factory=list)
    fell_at: list[str] = field(default_factory=list)
    """Per episode: for a fall on hardcore, the obstacle the hull had reached, else ""."""

    def add(self, episode_return: float, outcome: str, steps: int, fell_at: str = "") -> None:
        self.returns.append(float(episode_return))
        self.outcomes.append(outcome)
        self.steps.append(int(steps))
        self.fell_at.append(fell_at)

    def summary(self) -> dict:
        r = np.array(self.returns)
        n = len(r)
        return {
            "mean": float(r.mean()),
            "std": float(r.std()),
            "min": float(r.min()),
            "max": float(r.max()),
            "fall_rate": self.outcomes.count("fell") / n,
            "finish_rate": self.outcomes.count("finished") / n,
            "episodes": n,
            "falls_at": dict(Counter(kind for kind in self.fell_at if kind)),
            "returns": self.returns,
        }
