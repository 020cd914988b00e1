"""Parameter declaration with descriptors and ranges, so a bad YAML fails at start by name."""

import difflib
from typing import List, Optional, Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter


class ParameterError(ValueError):
    """A parameter value that passed its type and range but breaks a rule of the node."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"parameter '{name}': {message}")
        self.name = name


def declare_float(node: Node, name: str, default: float, low: float, high: float,
                  description: str, read_only: bool = False) -> float:
    """Declare a double parameter limited to [low, high] and return its value."""
    descriptor = ParameterDescriptor(
        description=description, read_only=read_only,
        floating_point_range=[FloatingPointRange(from_value=float(low), to_value=float(high))])
    return float(node.declare_parameter(name, float(default), descriptor).value)


def declare_int(node: Node, name: str, default: int, low: int, high: int,
                description: str, read_only: bool = False) -> int:
    """Declare an integer parameter limited to [low, high] and return its value."""
    descriptor = ParameterDescriptor(
        description=description, read_only=read_only,
        integer_range=[IntegerRange(from_value=int(low), to_value=int(high), step=1)])
    return int(node.declare_parameter(name, int(default), descriptor).value)


def declare_bool(node: Node, name: str, default: bool, description: str,
                 read_only: bool = False) -> bool:
    """Declare a boolean parameter and return its value."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    return bool(node.declare_parameter(name, bool(default), descriptor).value)


def declare_string(node: Node, name: str, default: str, description: str,
                   choices: Optional[Sequence[str]] = None, read_only: bool = False) -> str:
    """Declare a string parameter; with ``choices``, any other value raises ParameterError."""
    text = description if choices is None else f"{description} (one of: {', '.join(choices)})"
    descriptor = ParameterDescriptor(description=text, read_only=read_only)
    value = str(node.declare_parameter(name, default, descriptor).value)
    if choices is not None and value not in choices:
        raise ParameterError(name, f"'{value}' is not one of {list(choices)}")
    return value


def declare_float_list(node: Node, name: str, default: Sequence[float], description: str,
                       length: Optional[int] = None, low: Optional[float] = None,
                       high: Optional[float] = None, read_only: bool = False) -> List[float]:
    """Declare a double-array parameter, checking its length and element range."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    initial = [float(v) for v in default] if default else Parameter.Type.DOUBLE_ARRAY
    values = [float(v) for v in node.declare_parameter(name, initial, descriptor).value or []]
    if length is not None and len(values) != length:
        raise ParameterError(name, f'expected {length} values, got {len(values)}')
    for index, value in enumerate(values):
        if (low is not None and value < low) or (high is not None and value > high):
            raise ParameterError(name, f'element {index} = {value} is outside [{low}, {high}]')
    return values


def declare_string_list(node: Node, name: str, default: Sequence[str], description: str,
                        length: Optional[int] = None, read_only: bool = False) -> List[str]:
    """Declare a string-array parameter, checking its length."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    initial = list(default) if default else Parameter.Type.STRING_ARRAY
    values = [str(v) for v in node.declare_parameter(name, initial, descriptor).value or []]
    if length is not None and len(values) != length:
        raise ParameterError(name, f'expected {length} values, got {len(values)}')
    return values


class UnknownParameterError(ParameterError):
    """Overrides (a params file, ``-p``) that name parameters the node does not declare."""

    def __init__(self, node_name: str, unknown: Sequence[str], declared: Sequence[str]) -> None:
        hints = []
        for name in unknown:
            nearest = nearest_name(name, declared)
            if nearest:
                hints.append(f"'{name}' (did you mean '{nearest}'?)")
            else:
                hints.append(f"'{name}' (no declared name is like it; the nearest is "
                             f"'{nearest_name(name, declared, cutoff=0.0)}')")
        ValueError.__init__(
            self, f"node '{node_name}' does not declare {', '.join(hints)}: a misspelt "
            'parameter would otherwise be ignored and its default used (`ros2 param list` '
            'lists the declared ones)')
        self.name = unknown[0]
        self.unknown = list(unknown)


# How alike (difflib ratio) a declared name must be to be offered as the one meant.
NEAREST_NAME_CUTOFF = 0.6


def nearest_name(name: str, candidates: Sequence[str],
                 cutoff: float = NEAREST_NAME_CUTOFF) -> str:
    """Return the candidate most like ``name``, or '' when none is as alike as ``cutoff``."""
    matches = difflib.get_close_matches(name, sorted(candidates), n=1, cutoff=cutoff)
    return matches[0] if matches else ''


def reject_undeclared_overrides(node: Node) -> None:
    """
    Raise UnknownParameterError if an override given to ``node`` names no declared parameter.

    rclpy keeps every override it was given (params files, ``-p``), declared or not, and simply
    ignores the rest: a misspelt safety limit would leave the node on its default. Call this once
    the node has declared all its parameters (fes_common.node_main.run_node does).
    """
    # rclpy has no public accessor for the overrides a node was started with.
    overrides = getattr(node, '_parameter_overrides')
    unknown = sorted(name for name in overrides if not node.has_parameter(name))
    if unknown:
        declared = list(node.list_parameters([], 0).names)
        raise UnknownParameterError(node.get_fully_qualified_name(), unknown, declared)
