"""Gymnasium's BipedalWalker plus what the robot senses that the observation hides.

The physics stay Gymnasium's: this module only reads the Box2D bodies after each step (joint
torques, hull pose and acceleration) so the sim node can publish real units. No ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from walker_ros.robot.terrain import Terrain

ENV_ID = "BipedalWalker-v3"
HARDCORE_ENV_ID = "BipedalWalkerHardcore-v3"
FPS = 50
DT = 1.0 / FPS
GRAVITY = 10.0
FALL_REWARD = -100.0


class Stopped(Exception):
    """A stop was asked for while an env waited for its robot (RosWalkerEnv's should_stop):
    the step in progress is dropped, nothing else is lost."""


class EnvUnavailable(RuntimeError):
    """An env cannot go on (its robot left or stopped answering): training ends there."""


def make_env(hardcore: bool = False, **kwargs) -> gym.Env:
    """The registered env, with its time limit (1600 steps, or 2000 in hardcore)."""
    return gym.make(HARDCORE_ENV_ID if hardcore else ENV_ID, **kwargs)


@dataclass(frozen=True)
class RobotState:
    """One physics step as the robot's sensors see it, in SI units and Box2D's world axes
    (x forward, y up; angles counter-clockwise)."""

    hull_angle: float
    hull_angular_velocity: float
    hull_velocity: tuple[float, float]
    hull_acceleration: tuple[float, float]
    hull_position: tuple[float, float]
    joint_angles: tuple[float, float, float, float]
    joint_speeds: tuple[float, float, float, float]
    joint_torques: tuple[float, float, float, float]
    contacts: tuple[bool, bool]
    lidar_fractions: tuple[float, ...]


@dataclass(frozen=True)
class Step:
    """What one env step returns, plus the robot state behind the observation."""

    obs: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    state: RobotState
    fell: bool = False
    """The hull touched the ground (kept apart from the reward, which a caller may sum)."""

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    @property
    def outcome(self) -> str:
        """'fell', 'finished', 'time_limit', or 'running' for a step that does not end."""
        if self.terminated:
            return "fell" if self.fell else "finished"
        return "time_limit" if self.truncated else "running"


class WalkerSim:
    """A BipedalWalker env that reports the full robot state with every step."""

    def __init__(self, hardcore: bool = False, render_mode: str | None = None):
        self.hardcore = hardcore
        self.env = make_env(hardcore, render_mode=render_mode)  # "rgb_array": env.render() works
        self.terrain = Terrain()  # the obstacles of each episode's terrain
        self.terrain.attach(self.env.unwrapped)
        self._previous_velocity: tuple[float, float] | None = None

    def reset(self, seed: int | None = None) -> Step:
        """Start an episode; `seed` reseeds the RNG (Gymnasium rule: once, then continue)."""
        obs, _ = self.env.reset(seed=seed)
        self._previous_velocity = None
        return Step(obs, 0.0, False, False, self._read_state())

    def step(self, action: np.ndarray) -> Step:
        obs, reward, terminated, truncated, _ = self.env.step(action)
        fell = terminated and reward == FALL_REWARD  # BipedalWalker's game over is exactly -100
        return Step(obs, float(reward), terminated, truncated, self._read_state(), fell)

    def close(self) -> None:
        self.env.close()

    def _read_state(self) -> RobotState:
        walker = self.env.unwrapped
        hull = walker.hull
        velocity = (float(hull.linearVelocity[0]), float(hull.linearVelocity[1]))
        # Finite difference over one step; the first step of an episode reads as at rest.
        previous = self._previous_velocity or velocity
        self._previous_velocity = velocity
        acceleration = ((velocity[0] - previous[0]) * FPS, (velocity[1] - previous[1]) * FPS)
        joints = walker.joints
        return RobotState(
            hull_angle=float(hull.angle),
            hull_angular_velocity=float(hull.angularVelocity),
            hull_velocity=velocity,
            hull_acceleration=acceleration,
            hull_position=(float(hull.position[0]), float(hull.position[1])),
            joint_angles=tuple(float(j.angle) for j in joints),
            joint_speeds=tuple(float(j.speed) for j in joints),
            joint_torques=tuple(float(j.GetMotorTorque(FPS)) for j in joints),
            contacts=(bool(walker.legs[1].ground_contact), bool(walker.legs[3].ground_contact)),
            lidar_fractions=tuple(float(ray.fraction) for ray in walker.lidar),
        )


def specific_force(state: RobotState) -> tuple[float, float]:
    """What an accelerometer on the hull reads (x forward, z up in the hull's frame), m/s^2."""
    ax, az = state.hull_acceleration[0], state.hull_acceleration[1] + GRAVITY
    c, s = math.cos(state.hull_angle), math.sin(state.hull_angle)
    return (c * ax + s * az, -s * ax + c * az)
