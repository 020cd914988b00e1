"""
Angular velocity as in paper 002: inter-sample difference smoothed by a low-pass FIR filter.

Paper 002 (Methods): the knee angular velocity "was calculated from the knee angle inter-sample
difference (16-bit quantization, sampled at 100 Hz) and smoothed by a digital low-pass finite
impulse response filter (cut-off frequency between 25 and 30 Hz)". The paper gives neither the
length nor the window of the filter; this module designs a linear-phase windowed-sinc filter
(Hamming window, odd length) whose -3 dB frequency is placed exactly at the requested cut-off by
bisection on the sinc's cut-off (a windowed sinc is -6 dB, not -3 dB, at its nominal cut-off).

Delay: the symmetric filter delays by (taps - 1) / 2 samples, and the backward difference
estimates the derivative half a sample in the past, so the velocity lags the true one by
(taps - 1) / 2 + 1/2 samples: 35 ms with the default 7 taps at 100 Hz.
"""

import math
from typing import Optional

import numpy as np

HALF_POWER = 1.0 / math.sqrt(2.0)


def magnitude(taps: np.ndarray, frequency_hz: float, sample_rate_hz: float) -> float:
    """Return the magnitude response |H(f)| of an FIR filter at one frequency."""
    omega = 2.0 * math.pi * frequency_hz / sample_rate_hz
    n = np.arange(len(taps))
    return float(abs(np.sum(taps * np.exp(-1j * omega * n))))


def _windowed_sinc(num_taps: int, sinc_cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    m = np.arange(num_taps) - (num_taps - 1) / 2.0
    taps = np.sinc(2.0 * sinc_cutoff_hz / sample_rate_hz * m) * np.hamming(num_taps)
    return taps / np.sum(taps)   # unit gain at DC: a constant velocity passes unchanged


def design_lowpass(num_taps: int, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """
    Design a linear-phase low-pass FIR filter whose -3 dB point is ``cutoff_hz``.

    Raises ValueError when ``num_taps`` is even or below 5, or when no windowed sinc of that
    length reaches -3 dB at ``cutoff_hz`` below the Nyquist frequency.
    """
    nyquist = sample_rate_hz / 2.0
    if num_taps < 5 or num_taps % 2 == 0:
        raise ValueError(f'num_taps must be odd and at least 5, got {num_taps}')
    if not 0.0 < cutoff_hz < nyquist:
        raise ValueError(f'cutoff {cutoff_hz} Hz is outside (0, {nyquist}) Hz')
    low, high = 1e-6 * nyquist, nyquist
    if not (magnitude(_windowed_sinc(num_taps, low, sample_rate_hz), cutoff_hz, sample_rate_hz)
            < HALF_POWER
            < magnitude(_windowed_sinc(num_taps, high, sample_rate_hz), cutoff_hz,
                        sample_rate_hz)):
        raise ValueError(f'{num_taps} taps cannot place -3 dB at {cutoff_hz} Hz at '
                         f'{sample_rate_hz} Hz sampling')
    # |H(cutoff)| grows with the sinc's cut-off: bisect to within 1e-9 of the Nyquist band.
    while high - low > 1e-9 * nyquist:
        middle = 0.5 * (low + high)
        gain = magnitude(_windowed_sinc(num_taps, middle, sample_rate_hz), cutoff_hz,
                         sample_rate_hz)
        if gain < HALF_POWER:
            low = middle
        else:
            high = middle
    return _windowed_sinc(num_taps, 0.5 * (low + high), sample_rate_hz)


def delay_samples(num_taps: int) -> float:
    """Return the velocity estimate's lag in samples: filter group delay plus half a sample."""
    return (num_taps - 1) / 2.0 + 0.5


class VelocityEstimator:
    """
    Velocity of one angle: backward difference at the nominal rate, then the low-pass FIR.

    A non-finite angle resets the estimator and gives NaN; the first finite angle after a
    reset gives NaN too (no difference yet); the second fills the filter with its difference,
    so the first estimates are plain backward differences rather than a ramp from zero.
    """

    def __init__(self, taps: np.ndarray, sample_rate_hz: float) -> None:
        self._taps = np.asarray(taps, dtype=float)[::-1].copy()   # newest difference last
        self._rate = float(sample_rate_hz)
        self._history = np.zeros(len(self._taps))
        self._previous: Optional[float] = None
        self._primed = False

    def reset(self) -> None:
        """Forget the past: the next angle starts a new estimate."""
        self._previous = None
        self._primed = False

    def update(self, angle: float, periods: int = 1) -> float:
        """
        Add an angle sampled ``periods`` sample periods after the previous one; return rad/s.

        ``periods`` > 1 after dropped frames divides the difference by the real interval.
        """
        if not math.isfinite(angle):
            self.reset()
            return math.nan
        if self._previous is None:
            self._previous = angle
            return math.nan
        difference = (angle - self._previous) * self._rate / max(1, periods)
        self._previous = angle
        if not self._primed:
            self._history[:] = difference
            self._primed = True
        else:
            self._history[:-1] = self._history[1:]
            self._history[-1] = difference
        return float(np.dot(self._taps, self._history))
