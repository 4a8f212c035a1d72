"""What real robots bring, as conditions on the sim: sensor noise, command latency and loss,
weak or strong motors, a control loop slower than the physics, pushes. No ROS.

One module for the sim node, `walker-ros evaluate` and training alike, so a run under any
condition is the same function of its seed and commands everywhere. Every condition is off
by default, and then `PerturbedWalker` is exactly Gymnasium's env: no extra random draws,
no changed values. Each condition takes a value or a `low..high` range drawn anew at every
reset from the walker's seeded RNG (domain randomization).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import numpy as np

from walker_ros import contract
from walker_ros.robot.terrain import Terrain
from walker_ros.robot.walker_env import DT, RobotState, Step, WalkerSim

_SEED_SALT = 0x5EED_0BAD  # the perturbation RNG is apart from the env's own


class PerturbationError(ValueError):
    """A condition value that cannot be used (negative noise, zero strength, bad range)."""


@dataclass(frozen=True)
class Condition:
    """One parameter: its name (`perturb.<name>` on the sim), nominal value, unit and bounds."""

    name: str
    nominal: float
    unit: str
    description: str
    minimum: float
    maximum: float = math.inf
    integer: bool = False
    open_minimum: bool = False  # the minimum itself is refused (a strength of 0)
    eases: bool = False  # off nominal the run is easier: a curriculum ends at nominal
    hardcore_only: bool = False  # applies only on hardcore terrain (else never in force)


CONDITIONS = (
    Condition("noise.hull_angle", 0.0, "rad", "std of the IMU pitch noise", 0.0),
    Condition("noise.hull_angular_velocity", 0.0, "rad/s", "std of the IMU pitch-rate noise", 0.0),
    Condition("noise.hull_velocity", 0.0, "m/s", "std of the hull twist noise (x and z)", 0.0),
    Condition("noise.joint_position", 0.0, "rad", "std of the joint angle noise", 0.0),
    Condition("noise.joint_velocity", 0.0, "rad/s", "std of the joint speed noise", 0.0),
    Condition("noise.lidar", 0.0, "m", "std of the noise on lidar ranges that hit", 0.0),
    Condition(
        "effort_noise", 0.0, "N*m", "std of Gaussian noise added to each command's efforts", 0.0
    ),
    Condition(
        "command_delay",
        0,
        "physics steps",
        "a command takes effect this many steps late",
        0,
        integer=True,
    ),
    Condition(
        "command_drop",
        0.0,
        "probability",
        "each command is lost (the last one is held)",
        0.0,
        maximum=0.99,
    ),
    Condition(
        "command_late",
        0.0,
        "probability",
        "each command arrives 1..command_late_max steps late, in order (the last one is held)",
        0.0,
        maximum=0.99,
    ),
    Condition(
        "command_late_max",
        4,
        "physics steps",
        "the most steps a late command is late",
        1,
        integer=True,
    ),
    Condition(
        "motor_strength",
        1.0,
        "x",
        "scale on the torque the motors apply",
        0.0,
        open_minimum=True,
    ),
    Condition(
        "control_period",
        1,
        "physics steps",
        "lockstep: one command drives this many steps",
        1,
        integer=True,
    ),
    Condition("push_impulse", 0.0, "N*s", "horizontal impulse on the hull (0: no pushes)", 0.0),
    Condition(
        "push_interval", 2.0, "s", "mean time between pushes (Poisson)", 0.0, open_minimum=True
    ),
    Condition(
        "terrain_difficulty",
        1.0,
        "fraction",
        "hardcore: each stump, stairs or pit is kept with this probability, else grass",
        0.0,
        maximum=1.0,
        eases=True,
        hardcore_only=True,
    ),
)
BY_NAME = {c.name: c for c in CONDITIONS}
NOISE_SENSORS = tuple(c.name for c in CONDITIONS if c.name.startswith("noise."))
# Conditions that make a run easier off nominal (a curriculum ends with them at nominal).
EASING_CONDITIONS = tuple(c.name for c in CONDITIONS if c.eases)
# Conditions that draw from the episode's RNG at steps, not only at resets.
STEP_DRAWS = (*NOISE_SENSORS, "effort_noise", "command_drop", "command_late", "push_impulse")

# How many SI units of each sensor make one observation unit (BipedalWalker.step's scales;
# joint and velocity noise use the first component's: the hips', the forward speed's).
OBSERVATION_SCALE = {
    "noise.hull_angle": 1.0,
    "noise.hull_angular_velocity": contract.FPS / 2.0,
    "noise.hull_velocity": contract.FPS / (0.3 * contract.VIEWPORT_W / contract.SCALE),
    "noise.joint_position": 1.0,
    "noise.joint_velocity": contract.SPEED_HIP,
    "noise.lidar": contract.LIDAR_RANGE,
}


@dataclass(frozen=True)
class Span:
    """A value (low == high) or a uniform range drawn at each reset."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator, integer: bool) -> float:
        if self.low == self.high:
            return self.low
        if integer:
            return float(rng.integers(int(self.low), int(self.high) + 1))
        return float(rng.uniform(self.low, self.high))

    def __str__(self) -> str:
        return f"{self.low:g}" if self.low == self.high else f"{self.low:g}..{self.high:g}"


_RANGE = re.compile(r"^\s*\[?\s*([^,\]]+?)\s*(?:(?:\.\.|,)\s*([^,\]]+?))?\s*\]?\s*$")


def parse_span(name: str, value) -> Span:
    """A condition's value from a number, a [low, high] list or a 'low..high' string."""
    condition = BY_NAME.get(name)
    if condition is None:
        raise PerturbationError(f"unknown condition {name!r}; choose from {sorted(BY_NAME)}")
    parts = value
    if isinstance(value, str):
        match = _RANGE.match(value)
        if not match:
            raise PerturbationError(f"{name}: cannot parse {value!r} (a number or low..high)")
        parts = [v for v in match.groups() if v is not None]
    parts = list(parts) if isinstance(parts, Sequence | np.ndarray) else [parts]
    if not 1 <= len(parts) <= 2 or any(isinstance(p, bool) for p in parts):
        raise PerturbationError(f"{name}: expected a number or [low, high], got {value!r}")
    try:
        numbers = [float(p) for p in parts]
    except (TypeError, ValueError):
        raise PerturbationError(f"{name}: cannot parse {value!r} (a number or low..high)") from None
    low, high = numbers[0], numbers[-1]
    if not all(map(math.isfinite, numbers)) or low > high:
        raise PerturbationError(f"{name}: need finite low <= high, got {value!r}")
    if condition.integer and not all(n.is_integer() for n in numbers):
        raise PerturbationError(f"{name}: must be a whole number of {condition.unit}")
    below = low <= condition.minimum if condition.open_minimum else low < condition.minimum
    if below or high > condition.maximum:
        bound = ">" if condition.open_minimum else ">="
        limit = f"{bound} {condition.minimum:g}"
        if math.isfinite(condition.maximum):
            limit += f" and <= {condition.maximum:g}"
        raise PerturbationError(f"{name}: must be {limit} {condition.unit}, got {value!r}")
    return Span(low, high)


@dataclass(frozen=True)
class Conditions:
    """The spec of a run: a Span per condition; absent ones are nominal."""

    spans: Mapping[str, Span] = dataclasses.field(default_factory=dict)

    @classmethod
    def parse(cls, values: Mapping[str, object]) -> Conditions:
        """From {name: number | [low, high] | 'low..high'}; PerturbationError when unusable."""
        spans = {name: parse_span(name, v) for name, v in values.items()}
        nominal = {n for n, s in spans.items() if s == Span(BY_NAME[n].nominal, BY_NAME[n].nominal)}
        return cls({n: s for n, s in spans.items() if n not in nominal})

    @classmethod
    def from_pairs(cls, pairs: Sequence[str]) -> Conditions:
        """From 'name=value' strings (the command line's --perturb)."""
        values = {}
        for pair in pairs:
            name, sep, value = pair.partition("=")
            if not sep:
                raise PerturbationError(f"expected NAME=VALUE, got {pair!r}")
            values[name.strip()] = value
        return cls.parse(values)

    @property
    def nominal(self) -> bool:
        return not self.spans

    @property
    def draws_at_steps(self) -> bool:
        """Whether an episode's draws depend on the steps before it, not only on the resets."""
        return any(name in self.spans for name in STEP_DRAWS)

    def draw(self, rng: np.random.Generator) -> dict[str, float]:
        """One episode's values of every condition, in CONDITIONS order (fixed draw order)."""
        values = {}
        for c in CONDITIONS:
            span = self.spans.get(c.name)
            values[c.name] = c.nominal if span is None else span.draw(rng, c.integer)
        return values

    def scaled(self, fraction: float) -> Conditions:
        """Every span moved `fraction` of the way from nominal (a training curriculum), or
        for a condition that eases the run (the terrain) from the span to nominal;
        whole-number conditions round their bounds."""
        spans = {}
        for name, span in self.spans.items():
            c = BY_NAME[name]
            if c.eases:
                low, high = (x + fraction * (c.nominal - x) for x in (span.low, span.high))
            else:
                low, high = (c.nominal + fraction * (x - c.nominal) for x in (span.low, span.high))
            if c.integer:
                low, high = round(low), round(high)
            spans[name] = Span(low, high)
        return Conditions(spans)


def observation_noise(level: float) -> dict[str, float]:
    """Per-sensor noise stds, in each message's units, for `level` in observation units."""
    return {name: level * scale for name, scale in OBSERVATION_SCALE.items()}


class _ScaledMotor:
    """A Box2D revolute joint whose maxMotorTorque is scaled as the env sets it: the motor is
    weaker or stronger, the env's code and the rest of the joint untouched."""

    __slots__ = ("_joint", "_scale")

    def __init__(self, joint, scale: float):
        object.__setattr__(self, "_joint", joint)
        object.__setattr__(self, "_scale", scale)

    def __getattr__(self, name: str):
        return getattr(self._joint, name)

    def __setattr__(self, name: str, value) -> None:
        if name == "maxMotorTorque":
            value = value * self._scale
        setattr(self._joint, name, value)


class PerturbedWalker:
    """A WalkerSim under Conditions. `step(action)` is one command (lockstep);
    `receive` + `physics_step` are the same pieces for a realtime loop."""

    def __init__(self, conditions: Conditions | None = None, hardcore: bool = False, **kwargs):
        self.conditions = conditions or Conditions()
        self.sim = WalkerSim(hardcore, **kwargs)
        self.rng = np.random.default_rng(_SEED_SALT)
        self.values: dict[str, float] = {}
        self.pushes = 0

    @property
    def env(self):
        return self.sim.env

    @property
    def hardcore(self) -> bool:
        return self.sim.hardcore

    @property
    def terrain(self) -> Terrain:
        return self.sim.terrain

    def fell_at(self, step: Step) -> str:
        """For a step that fell on hardcore, the obstacle the hull had reached ("" otherwise)."""
        return self.terrain.reached(step.state.hull_position[0]) if step.fell else ""

    def close(self) -> None:
        self.sim.close()

    def reset(self, seed: int | None = None) -> Step:
        """Start an episode and draw its conditions; `seed` reseeds env and conditions."""
        if seed is not None:
            self.rng = np.random.default_rng([seed, _SEED_SALT])
        self.values = v = self.conditions.draw(self.rng)
        self.sim.terrain.keep, self.sim.terrain.rng = v["terrain_difficulty"], self.rng
        step = self.sim.reset(seed=seed)
        if v["motor_strength"] != 1.0:
            walker = self.env.unwrapped
            walker.joints = [_ScaledMotor(j, v["motor_strength"]) for j in walker.joints]
        self.delayed = deque([np.zeros(4, np.float32)] * int(v["command_delay"]))
        self.held = np.zeros(4, np.float32)  # the last command received
        self.in_flight: deque[tuple[int, np.ndarray]] = deque()  # late: (arrival step, command)
        self.last_arrival = 0
        self.latched = self.held
        self.applied = self.held  # what the last physics step gave the motors
        self.since_latch = 0
        self.push_probability = DT / v["push_interval"] if v["push_impulse"] > 0 else 0.0
        self.pushes = 0
        self.episode_steps = 0  # physics steps
        return self._sensed(step)

    def release(self) -> None:
        """Commands stopped (a realtime timeout): zero effort from the next latch on."""
        self.held = np.zeros(4, np.float32)
        self.in_flight.clear()

    def in_force(self) -> dict[str, float]:
        """This episode's values of the conditions that are not nominal (and apply: the
        terrain's only on hardcore)."""
        return {
            n: x
            for n, x in self.values.items()
            if x != BY_NAME[n].nominal and (self.hardcore or not BY_NAME[n].hardcore_only)
        }

    def receive(self, action: np.ndarray) -> bool:
        """A command arrives: False when it is lost (the last one stays held). A late one
        (command_late) is held back until its arrival step; commands keep their order, so
        one behind a late one waits for it, and the newest arrived is the one applied."""
        drop = self.values["command_drop"]
        if drop > 0 and self.rng.random() < drop:
            return False
        action = np.asarray(action, dtype=np.float32)
        late = self.values["command_late"]
        if late > 0:
            lateness = 0
            if self.rng.random() < late:
                lateness = int(self.rng.integers(1, int(self.values["command_late_max"]) + 1))
            self.last_arrival = max(self.last_arrival, self.episode_steps + lateness)
            self.in_flight.append((self.last_arrival, action))
            return True
        self.held = action
        return True

    def physics_step(self) -> Step:
        """One physics step with the held command, latched every control_period steps."""
        v = self.values
        while self.in_flight and self.in_flight[0][0] <= self.episode_steps:
            self.held = self.in_flight.popleft()[1]
        if self.since_latch % int(v["control_period"]) == 0:
            self.latched = self.held
            if v["effort_noise"] > 0:
                noise = self.rng.normal(0.0, v["effort_noise"] / contract.MAX_EFFORT, 4)
                self.latched = np.clip(self.held + noise, -1.0, 1.0).astype(np.float32)
        self.since_latch += 1
        applied = self.latched
        if self.delayed:
            self.delayed.append(applied)
            applied = self.delayed.popleft()
        if self.push_probability and self.rng.random() < self.push_probability:
            hull = self.env.unwrapped.hull
            direction = 1.0 if self.rng.random() < 0.5 else -1.0
            hull.ApplyLinearImpulse((direction * v["push_impulse"], 0.0), hull.worldCenter, True)
            self.pushes += 1
        self.episode_steps += 1
        self.applied = applied
        return self._sensed(self.sim.step(applied))

    def step(self, action: np.ndarray) -> Step:
        """One command: control_period physics steps (fewer if the episode ends); rewards add."""
        self.receive(action)
        total = 0.0
        for _ in range(int(self.values["control_period"])):
            step = self.physics_step()
            total += step.reward
            if step.done:
                break
        return dataclasses.replace(step, reward=total)

    def _sensed(self, step: Step) -> Step:
        """The step as the sensors report it: noisy readings in the message units."""
        v = self.values
        if not any(v[name] > 0 for name in NOISE_SENSORS):
            return step
        state = noisy_state(step.state, v, self.rng)
        return dataclasses.replace(step, obs=contract.state_observation(state), state=state)


def noisy_state(state: RobotState, v: Mapping[str, float], rng: np.random.Generator) -> RobotState:
    """`state` with Gaussian noise on every noisy sensor (draws in a fixed order)."""

    def noisy(values, std):
        if std <= 0:
            return values
        return tuple(float(x) for x in np.asarray(values) + rng.normal(0.0, std, len(values)))

    lidar_std = v["noise.lidar"] / contract.LIDAR_RANGE
    lidar = state.lidar_fractions
    if lidar_std > 0:
        noise = rng.normal(0.0, lidar_std, len(lidar))
        # A ray with no return stays without one; a hit stays a hit within range.
        lidar = tuple(
            f if f >= 1.0 else float(min(max(f + n, 0.0), 0.9999)) for f, n in zip(lidar, noise)
        )
    return dataclasses.replace(
        state,
        hull_angle=noisy((state.hull_angle,), v["noise.hull_angle"])[0],
        hull_angular_velocity=noisy(
            (state.hull_angular_velocity,), v["noise.hull_angular_velocity"]
        )[0],
        hull_velocity=noisy(state.hull_velocity, v["noise.hull_velocity"]),
        joint_angles=noisy(state.joint_angles, v["noise.joint_position"]),
        joint_speeds=noisy(state.joint_speeds, v["noise.joint_velocity"]),
        lidar_fractions=lidar,
    )


class PerturbedEnv(gym.Env):
    """A Gymnasium Env over PerturbedWalker (training under domain randomization). Its
    observation is what the sim's messages say; a step is one command."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, conditions: Conditions | None = None, hardcore: bool = False):
        self.conditions = conditions or Conditions()
        self.walker = PerturbedWalker(conditions, hardcore)
        self.observation_space = self.walker.env.observation_space
        self.action_space = self.walker.env.action_space

    def set_difficulty(self, fraction: float) -> None:
        """From the next reset on, the conditions are `fraction` of the way from nominal."""
        self.walker.conditions = self.conditions.scaled(fraction)

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        return self.walker.reset(seed=seed).obs, {}

    def step(self, action):
        step = self.walker.step(np.clip(action, -1.0, 1.0).astype(np.float32))
        return step.obs, step.reward, step.terminated, step.truncated, {"outcome": step.outcome}

    def close(self) -> None:
        self.walker.close()
