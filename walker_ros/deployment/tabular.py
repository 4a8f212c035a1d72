"""The tabular learners' deployed act and their `.npz` models (qlearning.npz,
monte_carlo.npz): numpy alone, so a policy node runs them without the learners
(walker_ros.learning.tabular). Read with `allow_pickle=False`: loading one never runs code.
No ROS."""

from __future__ import annotations

import bisect
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from walker_ros.contract import ACT_DIM, OBS_DIM, Act
from walker_ros.deployment.npz import read_npz
from walker_ros.errors import ModelError

QLEARNING_FORMAT = "walker_ros.tabular.qlearning/1"
MONTE_CARLO_FORMAT = "walker_ros.tabular.monte_carlo/1"
# Each format's tables (as the learner keeps them) and the learner's name.
TABLES = {
    QLEARNING_FORMAT: {"q": np.float64},
    MONTE_CARLO_FORMAT: {"returns_sum": np.float64, "counts": np.int64},
}
LEARNERS = {QLEARNING_FORMAT: "QLearning", MONTE_CARLO_FORMAT: "MonteCarlo"}


@dataclass(frozen=True)
class Discretizer:
    """Bucketed state: each chosen observation feature is cut at fixed edges.

    Feature `i` falls in bucket `bisect_right(edges[i], obs[features[i]])`, one of
    `len(edges[i]) + 1`; the buckets combine mixed-radix into one index in
    `[0, n_states)`. The defaults keep only what decides balance and gait phase, so the table
    stays at 6,480 states, of which a default training run visits about a fifth:

    - hull angle (obs 0), 5 buckets: pitching forward, a little forward, level, leaning back
      (where the split-leg stance rests, about 0.45 rad), falling back. The last cut matters:
      without it a resting stance and a backward fall share a state;
    - hull angular velocity (obs 1), 3 buckets: pitching forward, steady, pitching back;
    - horizontal velocity (obs 2), 3 buckets: backwards, slow, moving on;
    - hip angles (obs 4, 9), 3 buckets each: leg behind, under, ahead of the hull;
    - knee angles (obs 6, 11), 2 buckets each: bent or straight;
    - foot contacts (obs 8, 13), 2 buckets each.

    Lidar (obs 14-23) is left out: on flat ground it says little a greedy table can use.
    """

    features: tuple[int, ...] = (0, 1, 2, 4, 9, 6, 11, 8, 13)
    """Observation indices, in the order their buckets are combined."""
    edges: tuple[tuple[float, ...], ...] = (
        (-0.25, -0.05, 0.2, 0.6),
        (-0.05, 0.05),
        (0.0, 0.1),
        (-0.3, 0.4),
        (-0.3, 0.4),
        (0.2,),
        (0.2,),
        (0.5,),
        (0.5,),
    )
    """Ascending cut points per feature; a feature with k edges has k + 1 buckets."""

    def __post_init__(self) -> None:
        if len(self.features) != len(self.edges) or not self.features:
            raise ValueError("Discretizer needs one edge list per feature")
        for index, cuts in zip(self.features, self.edges, strict=True):
            if not 0 <= index < OBS_DIM:
                raise ValueError(f"feature index {index} is outside the observation")
            if not cuts or list(cuts) != sorted(cuts):
                raise ValueError(f"edges of feature {index} must be non-empty and ascending")

    @property
    def sizes(self) -> tuple[int, ...]:
        """Buckets per feature."""
        return tuple(len(cuts) + 1 for cuts in self.edges)

    @property
    def n_states(self) -> int:
        """Size of the state space: the product of the bucket counts."""
        return int(np.prod(self.sizes))

    def __call__(self, obs: Sequence[float] | np.ndarray) -> int:
        """The state index of one observation; plain Python because it runs every step."""
        index = 0
        for feature, cuts in zip(self.features, self.edges, strict=True):
            index = index * (len(cuts) + 1) + bisect.bisect_right(cuts, float(obs[feature]))
        return index

    def to_json(self) -> str:
        return json.dumps({"features": list(self.features), "edges": [list(e) for e in self.edges]})

    @classmethod
    def from_json(cls, text: str) -> Discretizer:
        fields = json.loads(text)
        return cls(
            features=tuple(int(i) for i in fields["features"]),
            edges=tuple(tuple(float(x) for x in cuts) for cuts in fields["edges"]),
        )


def check_actions(actions) -> np.ndarray:
    """An action set as float32, ValueError unless it is (n, 4) and within [-1, 1]."""
    actions = np.array(actions, dtype=np.float32)
    if actions.ndim != 2 or actions.shape[1] != ACT_DIM or not len(actions):
        raise ValueError(f"actions must be an (n, {ACT_DIM}) array")
    if not np.all(np.abs(actions) <= 1.0):
        raise ValueError("actions must lie in [-1, 1]")
    return actions


def check_format(path: Path, arrays: Mapping[str, np.ndarray], fmt: str) -> None:
    """ModelError unless the file's format is `fmt`."""
    found = arrays.get("format")
    if found is None or found.dtype.kind != "U" or str(found) != fmt:
        raise ModelError(f"{path}: not a {fmt} model")


def read_tables(
    arrays: Mapping[str, np.ndarray], expected: Mapping[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """The tables named in `expected`, each of its shape and dtype; ValueError (or KeyError)
    for one missing, of another shape, or holding NaN or infinity."""
    tables = {}
    for name, like in expected.items():
        table = arrays[name]
        if table.shape != like.shape or table.dtype.kind not in "fiu":
            raise ValueError(f"{name} is {table.dtype}{table.shape}, not {like.shape}")
        if not np.all(np.isfinite(table)):
            raise ValueError(f"{name} holds NaN or infinity")
        tables[name] = table.astype(like.dtype)
    return tables


class TabularPolicy:
    """The deployed act: the action of the best value of the observation's state (ties to
    the lowest index: action 0 holds). `values`: one row of action values per state."""

    def __init__(self, discretizer: Discretizer, actions: np.ndarray, values: np.ndarray):
        self.discretizer, self.actions, self.values = discretizer, actions, values

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.actions[int(np.argmax(self.values[self.discretizer(obs)]))].copy()


def greedy_values(fmt: str, tables: Mapping[str, np.ndarray]) -> np.ndarray:
    """Action values per state as greedy play ranks them: Q-learning's Q; Monte Carlo's
    mean returns of tried actions, untried ones last (-inf)."""
    if fmt == QLEARNING_FORMAT:
        return tables["q"]
    counts = tables["counts"]
    out = np.full(counts.shape, -np.inf)
    return np.divide(tables["returns_sum"], counts, out=out, where=counts > 0)


def load_tabular(path: str | Path, fmt: str) -> Act:
    """The deployed act of a tabular model file of format `fmt`; ModelError (one line) on
    any bad file."""
    path = Path(path)
    arrays = read_npz(path, "model")
    check_format(path, arrays, fmt)
    try:
        discretizer = Discretizer.from_json(str(arrays["discretizer"]))
        actions = check_actions(arrays["actions"])
        shape = (discretizer.n_states, len(actions))
        expected = {name: np.empty(shape, dtype) for name, dtype in TABLES[fmt].items()}
        tables = read_tables(arrays, expected)
    except (KeyError, TypeError, ValueError) as err:
        raise ModelError(f"{path}: model does not match {LEARNERS[fmt]}: {err}") from None
    return TabularPolicy(discretizer, actions, greedy_values(fmt, tables))
