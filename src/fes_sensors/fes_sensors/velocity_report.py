"""
Report the velocity FIR's response and its error on a known trajectory (``./fes bench``).

Run: ``python -m fes_sensors.velocity_report [--taps N] [--cutoff-hz F]``. The trajectory is
paper 002's sitting down, as a minimum-jerk knee flexion from 0 to 90 deg in 1.5 s (peak
112.5 deg/s), sampled at 100 Hz and quantised to 16 bits as the goniometer board does.
"""

import argparse
import math
from typing import Dict

from fes_sensors.boards import BOARDS
from fes_sensors.trajectories import quantise, sit_down_knee
from fes_sensors.velocity_filter import (delay_samples, design_lowpass, magnitude,
                                         VelocityEstimator)
import numpy as np


def velocity_error(num_taps: int = 7, cutoff_hz: float = 27.5,
                   duration_s: float = 2.5) -> Dict[str, float]:
    """
    Run the estimator over the quantised sit-down trajectory; return its errors in rad/s.

    ``rms``/``max`` compare with the true velocity at the same instant; ``rms_delayed`` and
    ``max_delayed`` with the true velocity one filter delay earlier (what remains once the
    documented delay is accounted for).
    """
    spec = BOARDS['goniometer']
    rate = spec.rate_hz
    t = np.arange(int(duration_s * rate)) / rate
    angle, velocity = sit_down_knee(t)
    counts = quantise(angle, spec.gain, spec.offset, spec.count_min, spec.count_max)
    measured = spec.gain * counts + spec.offset
    estimator = VelocityEstimator(design_lowpass(num_taps, cutoff_hz, rate), rate)
    estimate = np.array([estimator.update(float(a)) for a in measured])
    delay_s = delay_samples(num_taps) / rate
    _, delayed_truth = sit_down_knee(t - delay_s)
    valid = np.isfinite(estimate)
    now_error = estimate[valid] - velocity[valid]
    delayed_error = estimate[valid] - delayed_truth[valid]
    return {
        'peak_velocity': float(np.max(np.abs(velocity))),
        'delay_s': delay_s,
        'rms': float(np.sqrt(np.mean(now_error ** 2))),
        'max': float(np.max(np.abs(now_error))),
        'rms_delayed': float(np.sqrt(np.mean(delayed_error ** 2))),
        'max_delayed': float(np.max(np.abs(delayed_error))),
    }


def main() -> None:
    """Print the magnitude response and the velocity error."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('--taps', type=int, default=7)
    parser.add_argument('--cutoff-hz', type=float, default=27.5)
    args = parser.parse_args()
    rate = BOARDS['goniometer'].rate_hz
    taps = design_lowpass(args.taps, args.cutoff_hz, rate)
    print(f'FIR: {args.taps} taps, -3 dB at {args.cutoff_hz} Hz, {rate:.0f} Hz sampling')
    print('taps: ' + ', '.join(f'{h:.6f}' for h in taps))
    for f in (0.0, 5.0, 10.0, 20.0, 25.0, 27.5, 30.0, 40.0, 50.0):
        gain = magnitude(taps, f, rate)
        print(f'  |H({f:4.1f} Hz)| = {gain:.4f} ({20 * math.log10(max(gain, 1e-12)):6.2f} dB)')
    error = velocity_error(args.taps, args.cutoff_hz)
    deg = math.degrees
    print(f"delay {error['delay_s'] * 1e3:.1f} ms; sit-down knee, peak "
          f"{deg(error['peak_velocity']):.1f} deg/s, 16-bit, 100 Hz")
    print(f"  error vs true velocity now:       rms {deg(error['rms']):.3f} deg/s, "
          f"max {deg(error['max']):.3f} deg/s")
    print(f"  error vs true velocity delayed:   rms {deg(error['rms_delayed']):.3f} deg/s, "
          f"max {deg(error['max_delayed']):.3f} deg/s")


if __name__ == '__main__':
    main()
