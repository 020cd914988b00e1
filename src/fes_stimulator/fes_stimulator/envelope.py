"""
The safety envelope: what may reach the patient, whatever the controller asks for.

A pure class (no ROS) with the API of docs/contracts.md: ``command(t_s, pulse_width_us,
current_ma)`` for each command received and ``output(t_s)`` for what may be delivered at ``t_s``.
It applies, in this order (docs/architecture.md, "Safety"): NaN/inf replaced by zero, negative
values raised to zero, the per-channel patient limits under the device's absolute limits, a
bounded rate of increase of pulse width, current and charge per pulse, including from zero
(``rise_bound``), the command timeout (hold, then a linear ramp-down of the pulse width),
and the emergency-stop and fault latches, which only ``rearm`` clears. Outputs are whole numbers
(floored, so never above a limit) and pulse widths below the device's minimum are zero: the
output is exactly what goes on the wire.
"""

from dataclasses import dataclass
import enum
import math
from typing import List, Optional, Sequence, Tuple

from fes_common.contract import DeviceLimits, NUM_CHANNELS
from fes_stimulator.rise_bound import rise_channels, RiseRates


class EnvelopeState(enum.IntEnum):
    """Envelope states; the values are those of fes_msgs/StimulatorState ENVELOPE_*."""

    DISARMED = 0
    TRACKING = 1
    HOLDING = 2
    RAMPING_DOWN = 3
    ESTOP = 4
    FAULT = 5


LATCHED = (EnvelopeState.DISARMED, EnvelopeState.ESTOP, EnvelopeState.FAULT)


@dataclass(frozen=True)
class EnvelopeConfig:
    """Patient limits and timing of the envelope."""

    max_pulse_width_us: Sequence[float]   # patient maxima per channel (palpation tests)
    max_current_ma: Sequence[float]
    device: DeviceLimits
    rise_pulse_width_us_s: float = 2000.0  # bound on the rate of increase
    rise_current_ma_s: float = 500.0
    rise_charge_nc_s: float = 200000.0     # charge per pulse (us x mA = nC)
    command_timeout_s: float = 0.1         # silence after which the output is held
    hold_s: float = 0.5                    # how long it is held before the ramp-down
    ramp_down_s: float = 2.0               # pulse width ramps linearly to zero in this time
    max_rise_step_s: float = 0.1           # a gap between outputs never allows a bigger step

    def __post_init__(self) -> None:
        """Check lengths and signs, so that a bad configuration fails at construction."""
        for name in ('max_pulse_width_us', 'max_current_ma'):
            values = getattr(self, name)
            if len(values) != NUM_CHANNELS:
                raise ValueError(f'{name}: expected {NUM_CHANNELS} values, got {len(values)}')
            if any(not math.isfinite(v) or v < 0 for v in values):
                raise ValueError(f'{name}: every value must be finite and >= 0')
        for name in ('rise_pulse_width_us_s', 'rise_current_ma_s', 'rise_charge_nc_s',
                     'command_timeout_s', 'ramp_down_s', 'max_rise_step_s'):
            if not (getattr(self, name) > 0 and math.isfinite(getattr(self, name))):
                raise ValueError(f'{name} must be finite and > 0')
        if not (self.hold_s >= 0 and math.isfinite(self.hold_s)):
            raise ValueError('hold_s must be finite and >= 0')

    @property
    def rise_rates(self) -> RiseRates:
        """Return the rise bounds of a channel."""
        return RiseRates(self.rise_pulse_width_us_s, self.rise_current_ma_s,
                         self.rise_charge_nc_s)

    def limits(self) -> Tuple[List[float], List[float]]:
        """Return the effective per-channel maxima: patient limits under device limits."""
        return ([min(v, self.device.max_pulse_width_us) for v in self.max_pulse_width_us],
                [min(v, self.device.max_current_ma) for v in self.max_current_ma])


def _sanitise(values: Sequence[float], limits: Sequence[float]) -> Tuple[List[float], int, int]:
    """Return values with non-finite -> 0, negative -> 0 and above-limit -> limit, and counts."""
    out = []
    nonfinite = 0
    clamped = 0
    for value, limit in zip(values, limits):
        value = float(value)
        if not math.isfinite(value):
            nonfinite += 1
            value = 0.0
        elif value < 0.0:
            clamped += 1
            value = 0.0
        elif value > limit:
            clamped += 1
            value = limit
        out.append(value)
    return out, nonfinite, clamped


class SafetyEnvelope:
    """The last software guard between the controllers and the stimulator."""

    def __init__(self, config: EnvelopeConfig) -> None:
        self.config = config
        self._max_width, self._max_current = config.limits()
        self._rates = config.rise_rates
        self.state = EnvelopeState.DISARMED
        self.reason = 'not armed'
        self.commands_accepted = 0
        self.commands_rejected = 0
        self.values_clamped = 0
        self.nonfinite_values = 0
        self._zero()
        self._last_output_t: Optional[float] = None
        # Up to when the rise toward the target has been applied: an ``output`` without the
        # rise leaves it, so the next one with the rise covers that time (lockstep).
        self._rise_t: Optional[float] = None

    def _zero(self) -> None:
        self._target_width = [0.0] * NUM_CHANNELS
        self._target_current = [0.0] * NUM_CHANNELS
        self._width = [0.0] * NUM_CHANNELS
        self._current = [0.0] * NUM_CHANNELS
        self._last_command_t: Optional[float] = None
        self._ramp_from: List[float] = [0.0] * NUM_CHANNELS
        self._ramp_start_t = 0.0

    @property
    def armed(self) -> bool:
        """Whether output is allowed (not disarmed and no latch)."""
        return self.state not in LATCHED

    @property
    def last_command_t(self) -> Optional[float]:
        """Time of the last accepted command, None if none since arming."""
        return self._last_command_t

    def command(self, t_s: float, pulse_width_us: Sequence[float],
                current_ma: Sequence[float]) -> bool:
        """
        Take a requested command at time ``t_s``; return whether it was accepted.

        Rejected (and counted): wrong lengths, a time before the last command, or any command
        while disarmed or latched (it is dropped, never executed later).
        """
        if (len(pulse_width_us) != NUM_CHANNELS or len(current_ma) != NUM_CHANNELS
                or not math.isfinite(t_s) or not self.armed
                or (self._last_command_t is not None and t_s < self._last_command_t)):
            self.commands_rejected += 1
            return False
        width, bad_w, clamped_w = _sanitise(pulse_width_us, self._max_width)
        current, bad_c, clamped_c = _sanitise(current_ma, self._max_current)
        self.nonfinite_values += bad_w + bad_c
        self.values_clamped += clamped_w + clamped_c
        self._target_width = width
        self._target_current = current
        self._last_command_t = t_s
        self.commands_accepted += 1
        if self.state != EnvelopeState.TRACKING:
            self.state = EnvelopeState.TRACKING
            self.reason = ''
        return True

    def output(self, t_s: float, rise: bool = True) -> Tuple[List[float], List[float]]:
        """
        Advance to ``t_s`` and return (pulse widths us, currents mA) that may be delivered.

        With ``rise`` false the command timeout (hold, ramp-down) and the latches are applied
        but the rise toward the target is not: the time since the last rise is kept, and the
        next ``output`` with ``rise`` covers it (at most ``max_rise_step_s`` of it, as always).
        So in lockstep, where only a command's answer may move the output, the rise over a
        period is applied at the period's command, whatever the timer did meanwhile. Time spent
        holding, ramping down or latched is not kept: no rise is owed for it.
        """
        if self._last_output_t is None or t_s > self._last_output_t:
            self._last_output_t = t_s
        now = self._last_output_t
        if self._rise_t is None:
            self._rise_t = now
        dt = now - self._rise_t
        if not dt > 0.0:
            dt = 0.0          # (a time that is not a number never allows a rise)
        if not self.armed:
            self._rise_t = now
            return [0.0] * NUM_CHANNELS, [0.0] * NUM_CHANNELS
        cfg = self.config
        last = self._last_command_t
        if self.state == EnvelopeState.TRACKING and last is not None \
                and now - last > cfg.command_timeout_s:
            self.state = EnvelopeState.HOLDING
            self.reason = 'command timeout: holding'
        if self.state == EnvelopeState.HOLDING:
            # Held only after a command timed out, so a command time exists (without one,
            # the ramp down would start at once).
            hold_end = now if last is None else last + cfg.command_timeout_s + cfg.hold_s
            if now >= hold_end:
                self.state = EnvelopeState.RAMPING_DOWN
                self.reason = 'command timeout: ramping down'
                self._ramp_from = list(self._width)
                self._ramp_start_t = hold_end
        if self.state != EnvelopeState.TRACKING or rise:
            self._rise_t = now
        if self.state == EnvelopeState.TRACKING and rise:
            self._width, self._current = rise_channels(
                self._width, self._current, self._target_width, self._target_current,
                min(dt, cfg.max_rise_step_s), self._rates, cfg.device.min_pulse_width_us)
        elif self.state == EnvelopeState.RAMPING_DOWN:
            fraction = max(0.0, 1.0 - (now - self._ramp_start_t) / cfg.ramp_down_s)
            self._width = [min(w, f * fraction) for w, f in zip(self._width, self._ramp_from)]
            if fraction == 0.0:
                self._current = [0.0] * NUM_CHANNELS
        return self._quantised()

    def _quantised(self) -> Tuple[List[float], List[float]]:
        return quantise(self._width, self._current, self.config.device.min_pulse_width_us)

    def emergency_stop(self, reason: str = 'emergency stop') -> None:
        """Latch the emergency stop: output zero at once until ``rearm``."""
        self._zero()
        self.state = EnvelopeState.ESTOP
        self.reason = reason

    def fault(self, reason: str) -> None:
        """Latch a fault: output zero at once until ``rearm`` (an e-stop stays an e-stop)."""
        self._zero()
        if self.state != EnvelopeState.ESTOP:
            self.state = EnvelopeState.FAULT
            self.reason = reason

    def disarm(self, reason: str = 'disarmed') -> None:
        """Stop output (lifecycle deactivation); an e-stop or fault stays latched."""
        self._zero()
        if self.state not in (EnvelopeState.ESTOP, EnvelopeState.FAULT):
            self.state = EnvelopeState.DISARMED
            self.reason = reason

    def limit_targets(self, max_width: Sequence[float], max_current: Sequence[float]) -> None:
        """Lower the targets to at most these levels (a ceiling while no rise is allowed)."""
        self._target_width = [min(t, m) for t, m in zip(self._target_width, max_width)]
        self._target_current = [min(t, m) for t, m in zip(self._target_current, max_current)]

    def rearm(self) -> None:
        """Clear every latch; output starts from zero and follows only new commands."""
        if self.state in LATCHED:
            self._zero()
            self.state = EnvelopeState.TRACKING
            self.reason = ''


def quantise(width: Sequence[float], current: Sequence[float],
             min_pulse_width_us: float) -> Tuple[List[float], List[float]]:
    """
    Return what goes on the wire for these levels: whole us and mA, floored (never above a limit).

    A pulse width below the device's minimum, or a channel without current, is off (both zero).
    """
    out_width, out_current = [], []
    floor = math.floor
    for w, c in zip(width, current):
        w, c = floor(w), floor(c)
        on = w > 0 and w >= min_pulse_width_us and c > 0
        out_width.append(float(w) if on else 0.0)
        out_current.append(float(c) if on else 0.0)
    return out_width, out_current
