"""Gymnasium's BipedalWalker as a simulated ROS 2 robot.

The policy API (imported on first use, so `import walker_ros` stays free of rclpy):
`policy_node(act)` makes a policy node of an `act(obs) -> action` callable, `run_policy(...)`
is an executable's main (walker_ros.nodes.policy).
"""

from __future__ import annotations

from typing import Any

__all__ = ["PolicyNode", "policy_node", "run_policy"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from walker_ros.nodes import policy

        return getattr(policy, name)
    raise AttributeError(f"module 'walker_ros' has no attribute {name!r}")
