"""
A two-leg controller with the contract's API, built from one control law per leg.

docs/contracts.md: ``reset()`` and ``step(t_s, angles_rad, velocities_rad_s) ->
(pulse_width_us[8], current_ma[8])``. 002 tunes the left and right legs separately, so each leg
runs its own law with its own parameters, on its own knee angle and velocity.
"""

import math
from typing import Dict, Mapping, Optional, Tuple

from fes_control.controllers.channels import ChannelMap, Levels, MUSCLES, zero_levels
from fes_control.controllers.params import LEGS
import numpy as np

LegLevels = Dict[str, float]  # muscle -> pulse width, us


class LegLaw:
    """One leg's control law: pulse width per muscle from that leg's knee angle and velocity."""

    # False for the open-loop patterns that run without a knee angle (sensor-fault fallbacks).
    needs_knee = True

    def reset(self, start: LegLevels) -> None:
        """Start the law from the pulse widths in force at the hand-over (bumpless switching)."""
        self.start = dict(start)

    def step(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the pulse width (us) of each muscle, ``elapsed_s`` after the hand-over."""
        raise NotImplementedError


class BilateralController:
    """Run a ``LegLaw`` per leg and map the result to the eight stimulation channels."""

    def __init__(self, name: str, phase: int, laws: Mapping[str, LegLaw],
                 channel_map: Optional[ChannelMap] = None) -> None:
        self.name = name
        self._phase = phase
        self.laws: Mapping[str, LegLaw] = dict(laws)
        self.channel_map = channel_map or ChannelMap()
        self.levels: Levels = zero_levels()
        self._t0: Optional[float] = None
        self.needs_knee = any(law.needs_knee for law in self.laws.values())
        self.reset()

    @property
    def phase(self) -> int:
        """Return the fes_msgs/Phase constant this controller computes for."""
        return self._phase

    def reset(self) -> None:
        """Start from no stimulation."""
        self.handover(zero_levels())

    def handover(self, levels: Mapping[Tuple[str, str], float]) -> None:
        """Start from the given per-(muscle, leg) pulse widths, so switching is bumpless."""
        self.levels = {key: float(levels.get(key, 0.0)) for key in zero_levels()}
        self._t0 = None
        for leg, law in self.laws.items():
            law.reset({muscle: self.levels[(muscle, leg)] for muscle in MUSCLES})

    def step(self, t_s: float, angles_rad: Mapping[str, float],
             velocities_rad_s: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        """Return the requested pulse widths (us) and currents (mA) of the eight channels."""
        if self._t0 is None:
            self._t0 = t_s
        elapsed = t_s - self._t0
        for leg in LEGS:
            knee, velocity = math.nan, math.nan
            if self.laws[leg].needs_knee:
                knee = math.degrees(float(angles_rad[f'knee_{leg}']))
                velocity = math.degrees(float(velocities_rad_s[f'knee_{leg}']))
                if not (math.isfinite(knee) and math.isfinite(velocity)):
                    raise ValueError(
                        f'knee_{leg}: non-finite angle or velocity ({knee}, {velocity})')
            leg_levels = self.laws[leg].step(elapsed, knee, velocity)
            for muscle in MUSCLES:
                self.levels[(muscle, leg)] = float(leg_levels.get(muscle, 0.0))
        return self.channel_map.to_arrays(self.levels)
