"""
Health of a board's signals: stale, NaN, out of range, corrupted or dropped frames, disconnected.

Flag values are those of fes_msgs/SignalHealth (repeated here so this module needs no ROS).
Times are seconds on one clock chosen by the caller (the node's clock).
"""

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

FLAG_STALE = 1
FLAG_NAN = 2
FLAG_OUT_OF_RANGE = 4
FLAG_CORRUPTED = 8
FLAG_DISCONNECTED = 16

SEQUENCE_MODULO = 2 ** 32


class SequenceTracker:
    """
    Count frames missing from a board's sequence counter (which wraps at 2^32).

    A counter that goes backwards (half the counter range or more behind) is taken as a board
    restart or a duplicate: no frames are counted missing and tracking restarts from it.
    """

    def __init__(self) -> None:
        self._last: Optional[int] = None
        self.dropped = 0
        self.restarts = 0

    def reset(self) -> None:
        """Forget the last sequence number (after a reconnection)."""
        self._last = None

    def update(self, sequence: int) -> int:
        """Record a frame; return the sample periods since the previous one (1 = no gap)."""
        last, self._last = self._last, sequence % SEQUENCE_MODULO
        if last is None:
            return 1
        step = (self._last - last) % SEQUENCE_MODULO
        if step == 0 or step >= SEQUENCE_MODULO // 2:
            self.restarts += 1
            return 1
        self.dropped += step - 1
        return step


@dataclass
class SignalStatus:
    """The health of one signal at one instant (the fields of fes_msgs/SignalHealth)."""

    name: str
    flags: int
    age_s: float
    last_value: float


class HealthMonitor:
    """
    Per-signal flags and per-board counters, updated by frames and polled by a timer.

    - stale: no sample (valid or not) within ``stale_timeout_s``, or none yet;
    - NaN: the last sample was NaN or infinite;
    - out of range: the last sample was outside [low, high] or its count impossible for the ADC;
    - corrupted: a corrupted or dropped frame within the last ``corruption_window_s``;
    - disconnected: the board link is down (every signal of the board).
    """

    def __init__(self, names: Sequence[str], low: Sequence[float], high: Sequence[float],
                 stale_timeout_s: float, corruption_window_s: float) -> None:
        if not len(names) == len(low) == len(high):
            raise ValueError(f'{len(names)} names but {len(low)} lower and {len(high)} upper '
                             'limits')
        self._low = np.asarray(low, dtype=float)
        self._high = np.asarray(high, dtype=float)
        bad = np.nonzero(~(self._low < self._high))[0]
        if bad.size:
            raise ValueError(f"range of '{names[bad[0]]}' is empty: "
                             f'[{self._low[bad[0]]}, {self._high[bad[0]]}]')
        if stale_timeout_s <= 0.0 or corruption_window_s <= 0.0:
            raise ValueError('stale timeout and corruption window must be positive')
        self.names = list(names)
        self._stale_timeout = stale_timeout_s
        self._window = corruption_window_s
        count = len(self.names)
        self._last_sample_t = -math.inf
        self._last_valid_t = np.full(count, -math.inf)
        self._last_value = np.full(count, math.nan)
        self._nan = np.zeros(count, dtype=bool)
        self._out_of_range = np.zeros(count, dtype=bool)
        self._last_corruption_t = -math.inf
        self.connected = True
        self.frames_received = 0
        self.frames_corrupted = 0
        self.frames_dropped = 0
        self.nonfinite_samples = 0
        self.out_of_range_samples = 0
        self.disconnects = 0

    def record_frame(self, values: ArrayLike, now_s: float,
                     impossible: Optional[ArrayLike] = None) -> None:
        """Record one valid frame's SI values; ``impossible`` marks counts the ADC cannot give."""
        values_a = np.asarray(values, dtype=float)
        if values_a.shape != self._low.shape:
            raise ValueError(f'{values_a.size} values, expected {len(self.names)}')
        self.frames_received += 1
        self._last_sample_t = now_s
        self._nan = ~np.isfinite(values_a)
        outside = ~self._nan & ((values_a < self._low) | (values_a > self._high))
        if impossible is not None:
            outside |= np.asarray(impossible, dtype=bool) & ~self._nan
        self._out_of_range = outside
        valid = ~self._nan & ~outside
        self._last_valid_t[valid] = now_s
        self._last_value[valid] = values_a[valid]
        self.nonfinite_samples += int(np.count_nonzero(self._nan))
        self.out_of_range_samples += int(np.count_nonzero(outside))

    def record_corruption(self, now_s: float, corrupted: int = 0, dropped: int = 0) -> None:
        """Count corrupted frames (failed sync/checksum/shape) and dropped ones (sequence gap)."""
        if corrupted < 0 or dropped < 0:
            raise ValueError('counts of corrupted and dropped frames cannot be negative')
        if corrupted or dropped:
            self.frames_corrupted += corrupted
            self.frames_dropped += dropped
            self._last_corruption_t = now_s

    def set_connected(self, connected: bool) -> None:
        """Record the board link going up or down (a down transition counts a disconnect)."""
        if self.connected and not connected:
            self.disconnects += 1
        self.connected = connected

    def last_values(self) -> np.ndarray:
        """Return the last valid value of every signal (NaN where none yet)."""
        return self._last_value.copy()

    def status(self, now_s: float) -> List[SignalStatus]:
        """Return every signal's flags, age and last valid value at ``now_s``."""
        common = 0
        if now_s - self._last_sample_t > self._stale_timeout:
            common |= FLAG_STALE
        if now_s - self._last_corruption_t <= self._window:
            common |= FLAG_CORRUPTED
        if not self.connected:
            common |= FLAG_DISCONNECTED
        result = []
        for index, name in enumerate(self.names):
            flags = common
            if self._nan[index]:
                flags |= FLAG_NAN
            if self._out_of_range[index]:
                flags |= FLAG_OUT_OF_RANGE
            result.append(SignalStatus(name, flags, float(now_s - self._last_valid_t[index]),
                                       float(self._last_value[index])))
        return result
