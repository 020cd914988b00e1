"""Known joint trajectories for tests, the velocity-error report and the benchmarks."""

import math
from typing import Tuple

import numpy as np


def minimum_jerk(t_s: np.ndarray, start: float, end: float, t0_s: float,
                 duration_s: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return angle and angular velocity of a minimum-jerk move from ``start`` to ``end``.

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 for tau = (t - t0) / duration in [0, 1], held
    before and after; the peak velocity is 1.875 (end - start) / duration at mid-move.
    """
    tau = np.clip((np.asarray(t_s, dtype=float) - t0_s) / duration_s, 0.0, 1.0)
    shape = 10.0 * tau ** 3 - 15.0 * tau ** 4 + 6.0 * tau ** 5
    rate = (30.0 * tau ** 2 - 60.0 * tau ** 3 + 30.0 * tau ** 4) / duration_s
    return start + (end - start) * shape, (end - start) * rate


def sit_down_knee(t_s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return a sitting-down knee trajectory: 0 to 90 deg of flexion in 1.5 s, starting at 0.5 s.

    Its peak velocity, 1.875 * 90 / 1.5 = 112.5 deg/s, is that of the On/Off controller's
    knee-end velocities in paper 002 (90-115 deg/s).
    """
    return minimum_jerk(t_s, 0.0, math.pi / 2.0, 0.5, 1.5)


def quantise(angle_rad: np.ndarray, gain: float, offset: float, count_min: int,
             count_max: int) -> np.ndarray:
    """Return the counts an ideal ADC gives for ``angle = gain * counts + offset``."""
    counts = np.rint((np.asarray(angle_rad, dtype=float) - offset) / gain)
    return np.clip(counts, count_min, count_max).astype(np.int64)
