"""Node parameters as ROS users expect them, one rule for every node.

Each parameter is declared with a ParameterDescriptor (description, range, `read_only` unless
the node supports a change at run time), so `ros2 param describe` and `ros2 param set` tell the
truth. An integer where a float is declared is taken as that float, at start-up
(`-p real_time_factor:=4`) and at run time (`ros2 param set /sim real_time_factor 2`). A value
of the wrong type or out of range at start-up is a StartupError: one `error:` line, exit 2.

rclpy raises InvalidParameterTypeException from `declare_parameter` for an integer given to a
float, and its message names no fix. So `declare` first reads the value with dynamic typing,
checks it here, then declares the parameter statically typed with the checked value: the
descriptor ends up with its real type and rclpy's own checks guard every later change.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from walker_ros.nodes.spin import StartupError

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1

KIND_WORDS = {
    Parameter.Type.BOOL: "true or false",
    Parameter.Type.INTEGER: "an integer",
    Parameter.Type.DOUBLE: "a number",
    Parameter.Type.STRING: "a string",
    Parameter.Type.STRING_ARRAY: "a list of strings",
}

# Nodes whose integer-to-float conversion at run time is installed (one per node: rclpy
# concatenates what every pre-set callback returns).
_converting: weakref.WeakSet[Node] = weakref.WeakSet()


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    read_only: bool = True,
    minimum: float | None = None,
    maximum: float | None = None,
    choices: Sequence[str] = (),
) -> Any:
    """Declare `name` (its type is the default's) and return its checked value.

    `minimum` and `maximum` are inclusive and go into the descriptor's range; `choices` are
    the strings allowed. Start-up parameters are `read_only`: rclpy refuses a change."""
    kind = Parameter.Type.from_parameter_value(default)
    probe = ParameterDescriptor(dynamic_typing=True)
    given = node.declare_parameter(name, default, probe)
    node.undeclare_parameter(name)
    value = _checked(name, kind, given, minimum, maximum, choices)
    node.declare_parameter(
        name,
        value,
        _descriptor(kind, description, read_only, minimum, maximum, choices),
        ignore_override=True,
    )
    if node not in _converting:
        node.add_pre_set_parameters_callback(lambda params: _integers_as_floats(node, params))
        _converting.add(node)
    return value


def declare_names(node: Node, name: str, description: str) -> list[str]:
    """Declare a read-only list-of-strings parameter, empty unless given, and return its
    checked value.

    rclpy types an empty list as bytes, and a parameter declared with a type but no value
    makes `get_parameters` answer nothing for every name asked with it (`ros2 param dump`
    prints `{}`). So it is declared by type, set to its (maybe empty) list, then made
    read-only."""
    given = node.declare_parameter(name, None, ParameterDescriptor(dynamic_typing=True))
    node.undeclare_parameter(name)
    if given.type_ not in (Parameter.Type.NOT_SET, Parameter.Type.STRING_ARRAY):
        raise StartupError(f"parameter {name} must be a list of strings, got {given.value!r}")
    value = list(given.value or [])
    kind = Parameter.Type.STRING_ARRAY
    node.declare_parameter(name, kind, ParameterDescriptor(description=description))
    node.set_parameters([Parameter(name, kind, value)])
    descriptor = ParameterDescriptor(description=description, read_only=True, type=kind.value)
    node.set_descriptor(name, descriptor)
    return value


def _checked(
    name: str,
    kind: Parameter.Type,
    given: Parameter,
    minimum: float | None,
    maximum: float | None,
    choices: Sequence[str],
) -> Any:
    value = given.value
    if kind == Parameter.Type.DOUBLE and given.type_ == Parameter.Type.INTEGER:
        value = float(value)
    elif given.type_ != kind:
        got = "nothing" if given.type_ == Parameter.Type.NOT_SET else repr(value)
        raise StartupError(f"parameter {name} must be {KIND_WORDS[kind]}, got {got}")
    if choices and value not in choices:
        raise StartupError(f"parameter {name} must be one of {', '.join(choices)}, got {value!r}")
    if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
        if maximum is None:
            bounds = f">= {minimum}"
        elif minimum is None:
            bounds = f"<= {maximum}"
        else:
            bounds = f"in [{minimum}, {maximum}]"
        raise StartupError(f"parameter {name} must be {bounds}, got {value!r}")
    return value


def _descriptor(
    kind: Parameter.Type,
    description: str,
    read_only: bool,
    minimum: float | None,
    maximum: float | None,
    choices: Sequence[str],
) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if choices:
        descriptor.additional_constraints = f"one of: {', '.join(choices)}"
    if minimum is None and maximum is None:
        return descriptor
    if kind == Parameter.Type.INTEGER:
        low = INT64_MIN if minimum is None else int(minimum)
        high = INT64_MAX if maximum is None else int(maximum)
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    elif kind == Parameter.Type.DOUBLE:
        low = -math.inf if minimum is None else float(minimum)
        high = math.inf if maximum is None else float(maximum)
        descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
    return descriptor


def _integers_as_floats(node: Node, params: list[Parameter]) -> list[Parameter]:
    """`ros2 param set /sim real_time_factor 2`: the 2 becomes 2.0 for a float parameter."""
    converted = []
    for param in params:
        if param.type_ == Parameter.Type.INTEGER and node.has_parameter(param.name):
            descriptor = node.describe_parameter(param.name)
            if not descriptor.dynamic_typing and descriptor.type == ParameterType.PARAMETER_DOUBLE:
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
        converted.append(param)
    return converted
