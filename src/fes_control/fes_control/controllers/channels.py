"""
The stimulation channel map (docs/contracts.md): the muscle group and leg of each channel.

Controllers compute one pulse width per (muscle, leg); the map turns those into the 8-channel
arrays of fes_msgs/StimulationCommand, with the configured current on every channel that pulses.
"""

from typing import Dict, Mapping, Optional, Sequence, Tuple

from fes_common.contract import ANY_DEVICE_MAX_CURRENT_MA, DEFAULT_CHANNEL_MUSCLES
from fes_common.contract import MUSCLE_GROUPS as MUSCLES, NO_MUSCLE, NUM_CHANNELS
from fes_control.controllers.params import ControllerConfigError, LEGS, ParamSpec
from fes_control.controllers.params import validate_group
import numpy as np

# Per-leg currents. 002, III.A and III.B: "The current intensity has been kept constant at 110 mA".
CURRENT_SPECS = tuple(
    ParamSpec(f'{muscle}_current_ma', 110.0, 0.0, ANY_DEVICE_MAX_CURRENT_MA,
              f'{muscle} pulse amplitude, mA, constant (002 III.A: 110 mA)')
    for muscle in MUSCLES)

Levels = Dict[Tuple[str, str], float]  # (muscle, leg) -> pulse width, us


def zero_levels() -> Levels:
    """Return a pulse width of zero for every muscle of both legs."""
    return {(muscle, leg): 0.0 for leg in LEGS for muscle in MUSCLES}


class ChannelMap:
    """Map per-(muscle, leg) pulse widths to the eight channels, with the per-leg currents."""

    def __init__(self, channel_muscles: Sequence[str] = DEFAULT_CHANNEL_MUSCLES,
                 currents: Optional[Mapping[str, object]] = None) -> None:
        if len(channel_muscles) != NUM_CHANNELS:
            raise ControllerConfigError(
                'channel_muscles', f'expected {NUM_CHANNELS} entries, got {len(channel_muscles)}')
        valid = {f'{muscle}_{leg}' for muscle in MUSCLES for leg in LEGS}
        self.channels: Dict[int, Tuple[str, str]] = {}
        seen = set()
        for index, entry in enumerate(channel_muscles):
            if entry == NO_MUSCLE:
                continue
            if entry not in valid:
                raise ControllerConfigError(
                    'channel_muscles', f"entry {index} '{entry}' is not 'none' or one of "
                    f'{sorted(valid)}')
            if entry in seen:
                raise ControllerConfigError('channel_muscles', f"'{entry}' appears twice")
            seen.add(entry)
            muscle, leg = entry.rsplit('_', 1)
            self.channels[index] = (muscle, leg)
        table = validate_group('stimulation', CURRENT_SPECS, currents or {})
        self.current_ma = {(muscle, leg): table[leg][f'{muscle}_current_ma']
                           for leg in LEGS for muscle in MUSCLES}

    def to_arrays(self, levels: Mapping[Tuple[str, str], float]) -> Tuple[np.ndarray, np.ndarray]:
        """Return (pulse_width_us[8], current_ma[8]); a channel with no pulses gets 0 mA."""
        pulse_width = np.zeros(NUM_CHANNELS)
        current = np.zeros(NUM_CHANNELS)
        for index, key in self.channels.items():
            width = float(levels.get(key, 0.0))
            if width > 0.0:
                pulse_width[index] = width
                current[index] = self.current_ma[key]
        return pulse_width, current

    def to_levels(self, pulse_width_us: Sequence[float]) -> Levels:
        """Return the per-(muscle, leg) pulse widths of an 8-channel array (unmapped: zero)."""
        levels = zero_levels()
        for index, key in self.channels.items():
            levels[key] = float(pulse_width_us[index])
        return levels
