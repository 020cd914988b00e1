"""
The wall-clock outer bound on the output: no fresh command, no output beyond hold + ramp-down.

Plain Python. The safety envelope of the stimulator node holds and ramps down when commands
stop, on the node clock (sim time in lockstep). ``SilenceBound`` does the same on the wall clock
of the device I/O process, whatever happens to the node: once ``command_timeout_s`` of wall time
has passed since the last fresh command, the output may not rise above what it was then; after
``hold_s`` more it falls linearly to zero over ``ramp_down_s`` (the pulse width; the current
goes with it at the end), as the envelope does. While the node is well it ramps down first (its
time is at least as far on), so the bound only bites when the node falls behind wall time.
"""

from typing import List, Optional, Sequence, Tuple

from fes_stimulator.envelope import quantise


class SilenceBound:
    """Limit what is written by the time since the last fresh command, in wall time."""

    def __init__(self, command_timeout_s: float, hold_s: float, ramp_down_s: float,
                 min_pulse_width_us: float) -> None:
        if not command_timeout_s > 0 or not hold_s >= 0 or not ramp_down_s > 0:
            raise ValueError('command_timeout_s and ramp_down_s must be > 0, hold_s >= 0')
        self.command_timeout_s = command_timeout_s
        self.hold_s = hold_s
        self.ramp_down_s = ramp_down_s
        self.min_pulse_width_us = min_pulse_width_us
        self._fresh_s: Optional[float] = None
        self._held: Optional[Tuple[List[float], List[float]]] = None
        self.state = 'silent'

    def fresh(self, now_s: float) -> None:
        """Take a fresh command's output, arrived at ``now_s``."""
        self._fresh_s = now_s
        self._held = None

    def reset(self, now_s: float) -> None:
        """Start counting from ``now_s`` (the channel list starts, at zero)."""
        self.fresh(now_s)

    def passes(self, now_s: float) -> bool:
        """Whether the bound lets any output through unchanged at ``now_s`` (still tracking)."""
        return self._fresh_s is not None and now_s - self._fresh_s <= self.command_timeout_s

    def limit(self, now_s: float, width: Sequence[float],
              current: Sequence[float]) -> Tuple[List[float], List[float]]:
        """Return the output allowed at ``now_s`` for the requested one."""
        if self._fresh_s is None:
            self.state = 'silent'
            return [0.0] * len(width), [0.0] * len(current)
        silence = now_s - self._fresh_s
        if silence <= self.command_timeout_s:
            self.state = 'tracking'
            return list(width), list(current)
        if self._held is None:
            self._held = (list(width), list(current))
        held_width, held_current = self._held
        ramp_s = silence - self.command_timeout_s - self.hold_s
        fraction = 1.0 if ramp_s <= 0.0 else max(0.0, 1.0 - ramp_s / self.ramp_down_s)
        self.state = 'holding' if ramp_s <= 0.0 else ('ramping' if fraction > 0.0 else 'silent')
        out_width = [min(w, h * fraction) for w, h in zip(width, held_width)]
        out_current = [min(c, h) if fraction > 0.0 else 0.0
                       for c, h in zip(current, held_current)]
        return quantise(out_width, out_current, self.min_pulse_width_us)
