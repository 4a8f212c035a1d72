"""BipedalWalker's heuristic gait (Gymnasium's `BipedalWalkerHeuristics`, rewritten): a
three-phase state machine of PD targets for hips and knees. It keeps state, so it has a
`reset()`; its target speed is the ROS parameter `speed`."""

from __future__ import annotations

import numpy as np

from walker_ros import PolicyNode, run_policy

STAY_ON_ONE_LEG, PUT_OTHER_DOWN, PUSH_OFF = 1, 2, 3
SUPPORT_KNEE_ANGLE = 0.1


class HeuristicGait:
    """`act(obs) -> action` of the env's heuristic; `speed` 0.29 is the env's own."""

    def __init__(self, speed: float = 0.29):
        self.speed = speed
        self.reset()

    def reset(self) -> None:
        self.state = STAY_ON_ONE_LEG
        self.moving, self.supporting = 0, 1
        self.knee = SUPPORT_KNEE_ANGLE

    def __call__(self, s: np.ndarray) -> np.ndarray:
        moving, supporting = 4 + 5 * self.moving, 4 + 5 * self.supporting
        hip_target: list[float | None] = [None, None]
        knee_target: list[float | None] = [None, None]
        if self.state == STAY_ON_ONE_LEG:
            hip_target[self.moving], knee_target[self.moving] = 1.1, -0.6
            self.knee += 0.06 if s[2] > self.speed else 0.03
            self.knee = min(self.knee, SUPPORT_KNEE_ANGLE)
            knee_target[self.supporting] = self.knee
            if s[supporting] < 0.10:  # the supporting leg is behind
                self.state = PUT_OTHER_DOWN
        if self.state == PUT_OTHER_DOWN:
            hip_target[self.moving], knee_target[self.moving] = 0.1, SUPPORT_KNEE_ANGLE
            knee_target[self.supporting] = self.knee
            if s[moving + 4]:  # its foot touches the ground
                self.state = PUSH_OFF
                self.knee = min(s[moving + 2], SUPPORT_KNEE_ANGLE)
        if self.state == PUSH_OFF:
            knee_target[self.moving], knee_target[self.supporting] = self.knee, 1.0
            if s[supporting + 2] > 0.88 or s[2] > 1.2 * self.speed:
                self.state = STAY_ON_ONE_LEG
                self.moving, self.supporting = self.supporting, self.moving
        hip = [0.0, 0.0]
        knee = [0.0, 0.0]
        for leg, base in enumerate((4, 9)):
            if hip_target[leg]:
                hip[leg] = 0.9 * (hip_target[leg] - s[base]) - 0.25 * s[base + 1]
            if knee_target[leg]:
                knee[leg] = 4.0 * (knee_target[leg] - s[base + 2]) - 0.25 * s[base + 3]
            hip[leg] -= 0.9 * (0 - s[0]) - 1.5 * s[1]  # keep the hull level
            knee[leg] -= 15.0 * s[3]  # damp the vertical speed
        return np.clip(0.5 * np.array([hip[0], knee[0], hip[1], knee[1]]), -1.0, 1.0)


def make_act(node: PolicyNode) -> HeuristicGait:
    """The gait with the node's `speed` parameter."""
    return HeuristicGait(node.declare_parameter("speed", 0.29).value)


def main(args: list[str] | None = None) -> int:
    return run_policy(make_act=make_act, name="heuristic_policy", args=args)
