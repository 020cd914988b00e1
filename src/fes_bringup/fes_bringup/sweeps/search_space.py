"""
The parameters of each sit-down strategy that paper 002 says how to tune, and their ranges.

002 III.C: "The controller parameters are tuned from observation of each individual sitting
down ... First, the knee angles at points A and B are determined (0 to 10 deg and 80 to 90 deg
respectively). The form of the polynomial switching curve ... is defined by the maximum knee
angular velocity (point C) and the Ox intersections (points D and E). Suggested values for these
are 110 to 130 deg/s, -10 to 0 deg and 90 to 100 deg respectively. The zone is defined by the
zone width ... a suggested value is between 30 and 70 deg/s." For On/Off (002 II.D.1 after [18]):
the switching line's Ox intersection 90-100 deg and gradient -1.8 to -2.2 1/s, active between the
knee unlock angle 0-10 deg and sitting at 70-90 deg. Pulse widths and currents are the patient's
(palpation tests), not searched. Both legs get the same value (the leg parameters can differ,
but a symmetric search is what one simulated patient without a left/right difference supports).
"""

from dataclasses import dataclass
from typing import Dict, Mapping, Tuple

from fes_control.controllers.factory import GROUPS
from fes_control.controllers.params import leg_key, LEGS, ParamSpec


@dataclass(frozen=True)
class Dimension:
    """One searched parameter (both legs): group, name, 002's range, search step, source."""

    group: str
    name: str
    low: float
    high: float
    step: float
    source: str

    @property
    def key(self) -> str:
        """Return the name the search and its outputs use: ``group.name`` (no leg)."""
        return f'{self.group}.{self.name}'

    def leg_values(self, value: float) -> Dict[str, float]:
        """Return the flat controller parameters that set ``value`` on both legs."""
        return {leg_key(self.group, leg, self.name): on_grid(value) for leg in LEGS}


def on_grid(value: float) -> float:
    """Return a proposed value without the float residue of its step (-1.89, not -1.89...01)."""
    return round(float(value), 9)


SEARCH_SPACES: Mapping[str, Tuple[Dimension, ...]] = {
    'onzoff': (
        Dimension('sit_down', 'unlock_knee_deg', 0.0, 10.0, 0.5, '002 III.C: point A, 0-10 deg'),
        Dimension('sit_down', 'seat_knee_deg', 80.0, 90.0, 0.5, '002 III.C: point B, 80-90 deg'),
        Dimension('onzoff', 'max_velocity_deg_s', 110.0, 130.0, 1.0,
                  '002 III.C: point C, 110-130 deg/s'),
        Dimension('onzoff', 'ox_low_deg', -10.0, 0.0, 0.5, '002 III.C: point D, -10-0 deg'),
        Dimension('onzoff', 'ox_high_deg', 90.0, 100.0, 0.5, '002 III.C: point E, 90-100 deg'),
        Dimension('onzoff', 'zone_width_deg_s', 30.0, 70.0, 1.0,
                  '002 III.C: zone width Zw, 30-70 deg/s'),
    ),
    'onoff': (
        Dimension('sit_down', 'unlock_knee_deg', 0.0, 10.0, 0.5,
                  '002 II.D.1: knee unlock (point B), 0-10 deg'),
        Dimension('onoff', 'ox_deg', 90.0, 100.0, 0.5,
                  '002 II.D.1: Ox intersection (point A), 90-100 deg'),
        Dimension('onoff', 'gradient_1_s', -2.2, -1.8, 0.01,
                  '002 II.D.1: gradient, -1.8 to -2.2 1/s'),
        # 002 gives C 70-90 deg; the controller exits at most at the SitDown angle shared by
        # every strategy (sit_down.seat_knee_deg, 80 deg in the Fig. 7 file).
        Dimension('onoff', 'exit_knee_deg', 70.0, 80.0, 0.5,
                  '002 II.D.1: exit (point C), 70-90 deg, here at most the SitDown angle 80'),
    ),
}


def search_space(strategy: str) -> Tuple[Dimension, ...]:
    """Return the dimensions of ``strategy``, or say which strategies have ranges in 002."""
    try:
        return SEARCH_SPACES[strategy]
    except KeyError:
        raise ValueError(f'paper 002 suggests parameter ranges for {sorted(SEARCH_SPACES)}, '
                         f'not for {strategy!r}') from None


def spec_of(dimension: Dimension) -> ParamSpec:
    """Return the controller's ParamSpec of ``dimension`` (its accepted range and default)."""
    return next(s for s in GROUPS[dimension.group] if s.name == dimension.name)


def default_of(dimension: Dimension) -> float:
    """Return the controller's default of ``dimension`` (where a file does not set it)."""
    return spec_of(dimension).default
