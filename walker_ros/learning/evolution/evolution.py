"""Neuroevolution of a small tanh network: the seed paper's genetic algorithm and an ES beside it.

`ga` is the paper's proposal: a population of networks, the fittest kept as they are (the
elite), the rest of the next generation made by mutating an elite's weights and biases with
Gaussian noise (Such et al., "Deep Neuroevolution", 2017). `es` is OpenAI-ES (Salimans et al.,
2017): mirrored Gaussian perturbations of one network, centred-rank fitness, Adam on the
estimated gradient; the network it ships is that centre.

Every candidate of a generation plays the same episodes (common terrain seeds, drawn from the
seed and the generation), so a generation is a pure function of the state before it: the
population comes out bit for bit the same whoever evaluates it (in process or as Ray tasks),
and a run resumed from its checkpoint equals one that never stopped. No ROS, no torch.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from walker_ros.deployment.evolved import EvolvedPolicy, TanhNet
from walker_ros.errors import ModelError
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.robot.walker_env import FALL_REWARD

METHODS = ("ga", "es")


@dataclass
class EvolutionConfig:
    """One neuroevolution run; the defaults are the first stage of the shipped ga.npz's recipe
    (config/train_ga.yaml; docs/models.md)."""

    method: str = "ga"
    """'ga': elitist truncation selection and mutation; 'es': OpenAI-ES (see the module)."""
    population: int = 64
    """Candidates per generation (es: an even number, mirrored pairs)."""
    generations: int = 1000
    """Generations in all (a resumed run counts those it already did)."""
    episodes: int = 1
    """Episodes each candidate plays per generation; its fitness is their mean return."""
    sigma: float = 0.05
    """Standard deviation of the mutations (ga) or perturbations (es)."""
    elite: int = 8
    """ga: the fittest kept unchanged and used as the parents of the rest."""
    reevaluate: int = 0
    """ga: this many of the fittest play `reevaluate_episodes` more episodes, on terrain of
    their own, and the elite is chosen by their mean over all of them (Such et al.'s deep GA
    does so for its champion: a fitness of one or two episodes picks lucky mutants); 0: none,
    else at least `elite`."""
    reevaluate_episodes: int = 10
    learning_rate: float = 0.03
    """es: Adam's step size on the centre."""
    weight_decay: float = 0.005
    """es: L2 pull of the centre towards zero, as OpenAI-ES."""
    hidden: tuple[int, ...] = (40, 40)
    """Hidden layer widths of the tanh network (Ha's BipedalWalker net: 40, 40)."""
    seed: int = 0
    """Seeds the first network, the mutations and every generation's terrain."""
    hardcore: bool = False
    conditions: dict[str, str] = field(default_factory=dict)
    """Real-robot conditions every fitness episode runs under (walker_ros.robot.perturbations)."""
    fall_reward: float | None = None
    """Fitness-only reward for a fall instead of the env's -100 (None keeps -100)."""
    stall_steps: int = 150
    """A fitness episode ends when the hull has not gained STALL_DISTANCE on its furthest
    position for this many steps (a robot standing still teaches nothing); 0: never."""
    eval_interval: int = 10
    """Generations between evaluations of the network the run would ship (0: none)."""
    eval_episodes: int = 10
    eval_seed: int = 1_000_000
    init_policy: str | None = None
    """An evolved policy file (ga.npz, best.npz) the run starts from instead of a random
    network: the first generation's parent (ga) or centre (es). Its layout must be `hidden`."""

    def __post_init__(self):
        """ValueError for settings no run can take."""
        if self.method not in METHODS:
            raise ValueError(f"unknown method {self.method!r}: choose from {', '.join(METHODS)}")
        if self.method == "es" and self.population % 2:
            raise ValueError(
                f"es: the population must be even (mirrored pairs), got {self.population}"
            )
        if self.method == "ga" and not 1 <= self.elite < self.population:
            raise ValueError(
                f"ga: elite must be at least 1 and below the population ({self.population}), "
                f"got {self.elite}"
            )
        if (
            self.method == "ga"
            and self.reevaluate
            and not (
                self.elite <= self.reevaluate <= self.population and self.reevaluate_episodes >= 1
            )
        ):
            raise ValueError(
                f"ga: reevaluate must be 0 or from elite ({self.elite}) to the population "
                f"({self.population}) with reevaluate_episodes >= 1, got {self.reevaluate} "
                f"and {self.reevaluate_episodes}"
            )


STALL_DISTANCE = 0.5  # m of forward progress that resets the stall count (a stride: ~10 steps)


def play(
    spec: EnvSpec,
    net: TanhNet,
    candidates: np.ndarray,
    seeds: list[int],
    fall_reward: float | None = None,
    stall_steps: int = 0,
) -> tuple[np.ndarray, int]:
    """Every candidate's mean return over the episodes from `seeds` (one env, each episode
    reset with its seed), and the env steps taken. A Ray task or a plain call."""
    env = spec()
    fitness, steps = np.empty(len(candidates)), 0
    try:
        for index, params in enumerate(candidates):
            act, total = EvolvedPolicy(net, params), 0.0
            for seed in seeds:
                obs, _ = env.reset(seed=seed)
                furthest, stalled, done = env.unwrapped.hull.position[0], 0, False
                while not done:
                    obs, reward, terminated, truncated, _ = env.step(act(obs))
                    if terminated and reward == FALL_REWARD and fall_reward is not None:
                        reward = fall_reward
                    total += reward
                    steps += 1
                    x = env.unwrapped.hull.position[0]
                    if x > furthest + STALL_DISTANCE:
                        furthest, stalled = x, 0
                    else:
                        stalled += 1
                    done = terminated or truncated or 0 < stall_steps <= stalled
            fitness[index] = total / len(seeds)
    finally:
        env.close()
    return fitness, steps


def centred_ranks(fitness: np.ndarray) -> np.ndarray:
    """Ranks scaled to [-0.5, 0.5] (ties broken by position), as OpenAI-ES shapes fitness."""
    ranks = np.empty(len(fitness))
    ranks[np.argsort(fitness, kind="stable")] = np.arange(len(fitness))
    return ranks / (len(fitness) - 1) - 0.5


@dataclass
class Generation:
    """What one generation did: its fitness and the network to ship."""

    index: int
    fitness: np.ndarray
    shipped: np.ndarray
    shipped_fitness: float
    """The shipped network's fitness: its mean over every episode it played (re-evaluated
    ones included)."""


class Evolution:
    """The state of a run (population or centre, Adam moments) and one generation's step.

    `evaluate(candidates, seeds) -> (fitness, steps)` plays the candidates (see `play`); the
    trainer hands it one that fans the candidates out."""

    def __init__(self, config: EvolutionConfig, obs_dim: int = 24, act_dim: int = 4):
        self.config = config
        self.net = TanhNet(obs_dim, act_dim, tuple(config.hidden))
        first = self.net.initial(np.random.default_rng([config.seed, 0]))
        if config.init_policy:
            start = EvolvedPolicy.load(config.init_policy)
            if start.net.sizes != self.net.sizes:
                raise ModelError(
                    f"{config.init_policy}: a {'-'.join(map(str, start.net.sizes))} network, "
                    f"this run's is {'-'.join(map(str, self.net.sizes))}"
                )
            first = start.params.copy()
        self.generation = 0
        self.env_steps = 0
        if config.method == "ga":
            # Generation 0: the first network and mutants of it.
            noise = self._noise(config.population - 1)
            self.population = np.vstack([first, first + config.sigma * noise])
        else:
            self.centre = first.astype(np.float64)
            self.moments = np.zeros((2, self.net.size))
        self.shipped = first

    def _noise(self, rows: int) -> np.ndarray:
        """This generation's Gaussian noise, from the seed and the generation alone."""
        rng = np.random.default_rng([self.config.seed, 1, self.generation])
        return rng.standard_normal((rows, self.net.size), dtype=np.float32)

    def seeds(self) -> list[int]:
        """The terrain seeds every candidate of this generation plays."""
        start = (self.config.seed * 1_000_003 + self.generation * self.config.episodes) % 2**31
        return [start + k for k in range(self.config.episodes)]

    def reevaluation_seeds(self) -> list[int]:
        """The terrain seeds this generation's fittest play again (apart from every
        generation's own: from 2**30 on)."""
        n = self.config.reevaluate_episodes
        start = 2**30 + (self.config.seed * 1_000_003 + self.generation * n) % 2**30
        return [start + k for k in range(n)]

    def candidates(self) -> np.ndarray:
        if self.config.method == "ga":
            return self.population
        noise = self._noise(self.config.population // 2)
        centre = self.centre.astype(np.float32)
        return np.vstack([centre + self.config.sigma * noise, centre - self.config.sigma * noise])

    def step(self, evaluate: Callable[[np.ndarray, list[int]], tuple[np.ndarray, int]]):
        """Play this generation and make the next; returns its Generation."""
        cfg = self.config
        candidates = self.candidates()
        fitness, steps = evaluate(candidates, self.seeds())
        fitness = np.asarray(fitness, dtype=np.float64)
        if cfg.method == "ga":
            order = np.argsort(-fitness, kind="stable")
            ranked = fitness[order]
            if cfg.reevaluate:
                fittest = order[: cfg.reevaluate]
                again, more = evaluate(candidates[fittest], self.reevaluation_seeds())
                steps += more
                n, m = cfg.episodes, cfg.reevaluate_episodes
                pooled = (fitness[fittest] * n + np.asarray(again) * m) / (n + m)
                by_pooled = np.argsort(-pooled, kind="stable")
                order, ranked = fittest[by_pooled], pooled[by_pooled]
            elite = candidates[order[: cfg.elite]]
            self.shipped = elite[0].copy()
            shipped_fitness = float(ranked[0])
            self.generation += 1  # the children's noise belongs to the next generation
            noise = self._noise(cfg.population - cfg.elite)
            rng = np.random.default_rng([cfg.seed, 2, self.generation])
            parents = elite[rng.integers(0, cfg.elite, cfg.population - cfg.elite)]
            self.population = np.vstack([elite, parents + cfg.sigma * noise])
        else:
            half = cfg.population // 2
            weights = centred_ranks(fitness)
            noise = self._noise(half).astype(np.float64)
            gradient = (weights[:half] - weights[half:]) @ noise / (cfg.population * cfg.sigma)
            self._adam(gradient - cfg.weight_decay * self.centre)
            self.shipped = self.centre.astype(np.float32)
            shipped_fitness = float("nan")  # the centre does not play
            self.generation += 1
        self.env_steps += steps
        return Generation(self.generation - 1, fitness, self.shipped.copy(), shipped_fitness)

    def _adam(self, ascent: np.ndarray, beta1: float = 0.9, beta2: float = 0.999) -> None:
        t = self.generation + 1
        self.moments[0] = beta1 * self.moments[0] + (1 - beta1) * ascent
        self.moments[1] = beta2 * self.moments[1] + (1 - beta2) * ascent**2
        m_hat = self.moments[0] / (1 - beta1**t)
        v_hat = self.moments[1] / (1 - beta2**t)
        self.centre += self.config.learning_rate * m_hat / (np.sqrt(v_hat) + 1e-8)

    def state(self) -> dict[str, np.ndarray]:
        """Everything the next generation depends on (the checkpoint's arrays)."""
        state = {
            "generation": np.array(self.generation),
            "env_steps": np.array(self.env_steps),
            "shipped": self.shipped,
            "config": np.array(json.dumps(dataclasses.asdict(self.config))),
        }
        if self.config.method == "ga":
            return state | {"population": self.population}
        return state | {"centre": self.centre, "moments": self.moments}

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """ModelError when the checkpoint's run had another method or network."""
        theirs = json.loads(str(state["config"]))
        for key in ("method", "population", "hidden"):
            mine = dataclasses.asdict(self.config)[key]
            if list(np.atleast_1d(theirs[key])) != list(np.atleast_1d(mine)):
                raise ModelError(f"the checkpoint's {key} is {theirs[key]}, this run's {mine}")
        self.generation = int(state["generation"])
        self.env_steps = int(state["env_steps"])
        self.shipped = state["shipped"]
        if self.config.method == "ga":
            self.population = state["population"]
        else:
            self.centre, self.moments = state["centre"], state["moments"].copy()
            self.centre = self.centre.copy()
