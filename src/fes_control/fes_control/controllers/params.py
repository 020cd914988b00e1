"""
Controller parameters as a clinician sees them, with one table per controller and leg.

Each controller declares a tuple of ``ParamSpec`` (name, unit in the name, range, paper source).
The same table validates a plain dict (batch runs, tests) and declares the ROS parameters of the
controller node, so a bad value fails with the parameter's full dotted name either way.
"""

from dataclasses import dataclass
import math
from typing import Dict, Iterable, Mapping, Sequence

from fes_common.contract import SIDES

# The controllers' word for the sides: each leg has its own parameters (paper 002 III.C).
LEGS = SIDES


class ControllerConfigError(ValueError):
    """A controller parameter that is missing, of the wrong type, out of range or inconsistent."""

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"parameter '{name}': {message}")
        self.name = name


@dataclass(frozen=True)
class ParamSpec:
    """One numeric parameter: name (with unit suffix), default, allowed range, description."""

    name: str
    default: float
    low: float
    high: float
    description: str


def leg_key(group: str, leg: str, name: str) -> str:
    """Return the dotted parameter name of a per-leg parameter, e.g. ``onzoff.left.zone_...``."""
    return f'{group}.{leg}.{name}'


def validate_group(group: str, specs: Sequence[ParamSpec],
                   values: Mapping[str, object]) -> Dict[str, Dict[str, float]]:
    """
    Validate the per-leg parameters of one controller group from a flat dotted mapping.

    Missing parameters take their default; present ones must be finite numbers within the spec's
    range. Returns ``{leg: {name: value}}``. Unknown keys under ``group.<leg>.`` are an error,
    so a misspelt parameter never silently leaves the default in force.
    """
    known = {spec.name for spec in specs}
    for key in values:
        parts = key.split('.')
        if len(parts) == 3 and parts[0] == group and parts[1] in LEGS and parts[2] not in known:
            raise ControllerConfigError(key, f'unknown parameter (known: {sorted(known)})')
    result: Dict[str, Dict[str, float]] = {}
    for leg in LEGS:
        leg_values: Dict[str, float] = {}
        for spec in specs:
            key = leg_key(group, leg, spec.name)
            leg_values[spec.name] = check_value(key, values.get(key, spec.default), spec)
        result[leg] = leg_values
    return result


def check_value(key: str, raw: object, spec: ParamSpec) -> float:
    """Return ``raw`` as a float if it is a finite number within ``spec``'s range."""
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ControllerConfigError(key, f'expected a number, got {raw!r}')
    value = float(raw)
    if not math.isfinite(value):
        raise ControllerConfigError(key, f'expected a finite number, got {value}')
    if value < spec.low or value > spec.high:
        raise ControllerConfigError(
            key, f'{value} is outside [{spec.low}, {spec.high}] ({spec.description})')
    return value


def require_order(key: str, lower: float, upper: float, what: str) -> None:
    """Raise ControllerConfigError on ``key`` unless ``lower < upper``."""
    if not lower < upper:
        raise ControllerConfigError(key, f'{what} (got {lower} and {upper})')


def all_keys(group: str, specs: Iterable[ParamSpec]) -> Dict[str, ParamSpec]:
    """Return every dotted key of a group (both legs) with its spec, for declaring ROS params."""
    return {leg_key(group, leg, spec.name): spec for leg in LEGS for spec in specs}
