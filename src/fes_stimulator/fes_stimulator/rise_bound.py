"""
The rise bound of the envelope: pulse width, current and charge per pulse, including from zero.

Plain Python. Each quantity of a channel falls at once and rises by at most its rate times the
step. A channel that is off on the wire (no current, or a pulse width under the device's
minimum) stores no level the wire does not show: neither of its levels is further on than the
other's progress from zero (level / rate, in seconds), as if both had risen together. So a
channel turns on with a small pulse (at most the device's minimum width, and the current
reached while the width rose to it), never with the other quantity already high (0 -> 320 us
at 5 mA, or 0 -> 110 mA at 20 us, in one step). The charge per pulse (width x current,
us x mA = nC) rises by at most its own rate: when both rise, both rises are scaled by the same
factor.
"""

from dataclasses import dataclass
import math
from typing import List, Sequence, Tuple


@dataclass(frozen=True)
class RiseRates:
    """Bounds on the rate of increase of each quantity of a channel."""

    width_us_s: float
    current_ma_s: float
    charge_nc_s: float


def is_on(width: float, current: float, min_pulse_width_us: float) -> bool:
    """Whether these levels give a pulse on the wire (whole us and mA, the device's minimum)."""
    w = math.floor(width)
    return w > 0 and w >= min_pulse_width_us and math.floor(current) > 0


def _rise(level: float, target: float, max_step: float) -> float:
    return target if target <= level else min(target, level + max_step)


def _charge_scale(width: float, current: float, rise_w: float, rise_c: float,
                  max_charge: float) -> float:
    """Return k in [0, 1] with (width + k rise_w)(current + k rise_c) = max_charge, or 1."""
    if (width + rise_w) * (current + rise_c) <= max_charge:
        return 1.0
    a = rise_w * rise_c
    b = width * rise_c + current * rise_w
    c = width * current - max_charge        # <= 0: the falls came first
    if a == 0.0:
        return max(0.0, min(1.0, -c / b)) if b > 0.0 else 0.0
    return max(0.0, min(1.0, (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)))


def rise_channel(width: float, current: float, target_width: float, target_current: float,
                 step_s: float, rates: RiseRates,
                 min_pulse_width_us: float) -> Tuple[float, float]:
    """Return a channel's next (width, current) levels after ``step_s`` towards the targets."""
    charge_before = width * current
    fallen_w, fallen_c = min(width, target_width), min(current, target_current)
    new_w = _rise(fallen_w, target_width, rates.width_us_s * step_s)
    new_c = _rise(fallen_c, target_current, rates.current_ma_s * step_s)
    k = _charge_scale(fallen_w, fallen_c, new_w - fallen_w, new_c - fallen_c,
                      charge_before + rates.charge_nc_s * step_s)
    new_w = fallen_w + k * (new_w - fallen_w)
    new_c = fallen_c + k * (new_c - fallen_c)
    if not is_on(new_w, new_c, min_pulse_width_us):
        # Off on the wire: neither level may be further on than the other's progress from zero,
        # so the first pulse is small whichever quantity was asked for first.
        progress_s = min(new_w / rates.width_us_s, new_c / rates.current_ma_s)
        new_w = min(new_w, rates.width_us_s * progress_s)
        new_c = min(new_c, rates.current_ma_s * progress_s)
    return new_w, new_c


def rise_channels(width: Sequence[float], current: Sequence[float],
                  target_width: Sequence[float], target_current: Sequence[float],
                  step_s: float, rates: RiseRates,
                  min_pulse_width_us: float) -> Tuple[List[float], List[float]]:
    """Apply ``rise_channel`` to every channel."""
    out_w, out_c = [], []
    for w, c, tw, tc in zip(width, current, target_width, target_current):
        w, c = rise_channel(w, c, tw, tc, step_s, rates, min_pulse_width_us)
        out_w.append(w)
        out_c.append(c)
    return out_w, out_c
