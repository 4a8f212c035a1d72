"""Which terrain an episode ran, and hardcore terrain with fewer obstacles (a training
curriculum) from Gymnasium's own generator. No ROS.

BipedalWalker's `_generate_terrain` alternates grass with an obstacle it draws from the env's
RNG as `integers(1, 4)` (stump, stairs or pit). `Terrain` hands the generator that RNG with one
filter: each drawn obstacle is kept with probability `keep` (a draw from another RNG), else
its stretch stays grass. At keep 1 nothing else is drawn and nothing changes: the terrain is
Gymnasium's, draw for draw (tested step by step). It also notes where each obstacle starts,
so a fall can be put down to the obstacle the walker had reached.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from gymnasium.envs.box2d.bipedal_walker import TERRAIN_STEP

OBSTACLES = ("stump", "stairs", "pit")  # the generator's states 1, 2, 3 (0 is grass)
GRASS = 0
_OBSTACLE_DRAW = (1, len(OBSTACLES) + 1)  # the arguments of the generator's obstacle draw
REACH = 1.0  # m: the hull has reached an obstacle that starts less than this far ahead


class _ObstacleFilter:
    """The env's RNG as the terrain generator sees it (every other draw passes through)."""

    def __init__(self, terrain: Terrain, walker):
        self._terrain = terrain
        self._walker = walker
        self._env_rng = walker.np_random

    def integers(self, *args, **kwargs):
        value = self._env_rng.integers(*args, **kwargs)
        if args == _OBSTACLE_DRAW:  # at the last grass point; the obstacle starts at the next
            start = self._walker.terrain_x[-1] + TERRAIN_STEP
            return self._terrain.choose(int(value), start)
        return value

    def __getattr__(self, name: str):
        return getattr(self._env_rng, name)


class Terrain:
    """Counts the obstacles of each terrain an unwrapped BipedalWalker generates and thins
    them: from `attach` on, each is kept with probability `keep`, drawn from `rng`."""

    def __init__(self) -> None:
        self.keep = 1.0
        self.rng: np.random.Generator | None = None
        self.obstacles: Counter[str] = Counter()
        self.starts: list[tuple[float, str]] = []  # (x in m, kind) of each obstacle kept
        self.drawn = 0

    def attach(self, walker) -> None:
        """Generate `walker`'s terrains through this object (an attribute of that instance)."""
        generate = type(walker)._generate_terrain

        def generate_through_filter(hardcore: bool) -> None:
            self.obstacles, self.starts, self.drawn = Counter(), [], 0
            env_rng = walker.np_random
            walker._np_random = _ObstacleFilter(self, walker)
            try:
                generate(walker, hardcore)
            finally:
                walker._np_random = env_rng
            if hardcore and not self.drawn:
                raise RuntimeError(
                    "Gymnasium's terrain generator drew no obstacle as integers(1, 4): "
                    "walker_ros.robot.terrain no longer matches this Gymnasium"
                )

        walker._generate_terrain = generate_through_filter

    def choose(self, obstacle: int, start: float) -> int:
        """The generator drew `obstacle`, to start at x = `start`: it, or grass with
        probability 1 - keep."""
        self.drawn += 1
        if self.keep < 1.0 and self.rng.random() >= self.keep:
            return GRASS
        kind = OBSTACLES[obstacle - 1]
        self.obstacles[kind] += 1
        self.starts.append((start, kind))
        return obstacle

    def reached(self, x: float) -> str:
        """The kind of the last obstacle a hull at `x` has reached ("" before the first)."""
        kinds = [kind for start, kind in self.starts if start < x + REACH]
        return kinds[-1] if kinds else ""
