"""The `perturb.<name>` parameters of the sim and the trainer: one per real-robot condition.

Each takes a number, a [low, high] list or a 'low..high' string (drawn anew at every reset),
so `ros2 param list` shows one line per condition and a YAML file sets them as
`perturb: {motor_strength: [0.8, 1.2], command_delay: 1}`.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from walker_ros.nodes.spin import StartupError
from walker_ros.robot.perturbations import CONDITIONS, Conditions, PerturbationError

PREFIX = "perturb."


def declare_conditions(node: Node) -> Conditions:
    """Declare every condition (read-only: set at start-up) and parse them; a bad value is a
    StartupError (one `error:` line)."""
    values = {}
    for c in CONDITIONS:
        descriptor = ParameterDescriptor(
            description=f"{c.description} [{c.unit}]; a value or [low, high] drawn per episode",
            dynamic_typing=True,
            read_only=True,
        )
        default = int(c.nominal) if c.integer else float(c.nominal)
        values[c.name] = node.declare_parameter(PREFIX + c.name, default, descriptor).value
    try:
        return Conditions.parse(values)
    except PerturbationError as err:
        raise StartupError(f"parameter {PREFIX}{err}") from None
