"""Counts to SI units per channel (docs/contracts.md) and zeroing to a reference posture."""

from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike


class Calibration:
    """
    ``value = sign * (gain * counts + offset) - zero`` per channel.

    ``zero`` is 0 until ``set_zero`` makes the current values the reference (paper 002's
    automatic calibration when the patient stands: the current angles become full extension).
    """

    def __init__(self, gains: Sequence[float], offsets: Sequence[float],
                 signs: Sequence[float]) -> None:
        gains_a = np.asarray(gains, dtype=float)
        offsets_a = np.asarray(offsets, dtype=float)
        signs_a = np.asarray(signs, dtype=float)
        if not gains_a.shape == offsets_a.shape == signs_a.shape or gains_a.ndim != 1:
            raise ValueError(f'gains, offsets and signs differ in length: {len(gains)}, '
                             f'{len(offsets)}, {len(signs)}')
        if not (np.all(np.isfinite(gains_a)) and np.all(np.isfinite(offsets_a))):
            raise ValueError('gains and offsets must be finite')
        if np.any(gains_a == 0.0):
            raise ValueError(f'gain of channel {int(np.argmax(gains_a == 0.0))} is zero')
        if not np.all(np.isin(signs_a, (-1.0, 1.0))):
            raise ValueError('signs must be +1 or -1')
        self._gains = gains_a
        self._offsets = offsets_a
        self._signs = signs_a
        self._zero = np.zeros_like(gains_a)

    @property
    def channels(self) -> int:
        """Return the number of channels."""
        return len(self._gains)

    @property
    def zero(self) -> np.ndarray:
        """Return the zero reference subtracted from every channel (a copy)."""
        return self._zero.copy()

    def uncorrected(self, counts: Sequence[float]) -> np.ndarray:
        """Return ``sign * (gain * counts + offset)``, before the zero reference."""
        counts_a = np.asarray(counts, dtype=float)
        if counts_a.shape != self._gains.shape:
            raise ValueError(f'{counts_a.size} counts, expected {self.channels}')
        return self._signs * (self._gains * counts_a + self._offsets)

    def apply(self, counts: Sequence[float]) -> np.ndarray:
        """Return the calibrated values of one frame's counts (NaN counts give NaN)."""
        return self.uncorrected(counts) - self._zero

    def set_zero(self, uncorrected_values: ArrayLike,
                 max_correction: Optional[float] = None) -> np.ndarray:
        """
        Make ``uncorrected_values`` the new zero of every channel; return the new reference.

        Raises ValueError, leaving the old reference in place, when a value is not finite or
        (with ``max_correction``) further than ``max_correction`` from 0: zeroing a patient who
        is not in the reference posture would shift every later reading.
        """
        values = np.asarray(uncorrected_values, dtype=float)
        if values.shape != self._zero.shape:
            raise ValueError(f'{values.size} values, expected {self.channels}')
        if not np.all(np.isfinite(values)):
            raise ValueError(f'channel {int(np.argmax(~np.isfinite(values)))} is not finite')
        if max_correction is not None:
            worst = int(np.argmax(np.abs(values)))
            if abs(values[worst]) > max_correction:
                raise ValueError(f'channel {worst} is {values[worst]:.4f} from the reference, '
                                 f'more than the {max_correction:.4f} allowed')
        self._zero = values.copy()
        return self.zero

    def clear_zero(self) -> None:
        """Go back to the configured calibration without a zero reference."""
        self._zero = np.zeros_like(self._gains)


def counts_in_range(counts: Sequence[float], count_min: int, count_max: int) -> np.ndarray:
    """Return a mask of the counts the ADC can produce (outside = a broken link or board)."""
    counts_a = np.asarray(counts, dtype=float)
    return (counts_a >= count_min) & (counts_a <= count_max) & ~np.isnan(counts_a)
