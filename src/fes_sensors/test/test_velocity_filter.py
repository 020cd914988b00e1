"""The velocity FIR's magnitude response, and its error on a known trajectory."""

import math

from fes_sensors.velocity_filter import delay_samples, design_lowpass, VelocityEstimator
from fes_sensors.velocity_report import velocity_error
import numpy as np
import pytest
from scipy.signal import freqz

RATE_HZ = 100.0
HALF_POWER = 1.0 / math.sqrt(2.0)


def response(taps: np.ndarray, frequencies_hz: np.ndarray) -> np.ndarray:
    """|H(f)| by scipy (an implementation independent of the module's own)."""
    _, h = freqz(taps, worN=frequencies_hz, fs=RATE_HZ)
    return np.abs(h)


@pytest.mark.parametrize('num_taps', [5, 7, 9])
@pytest.mark.parametrize('cutoff_hz', [25.0, 27.5, 30.0])
def test_minus_3_db_point_lies_between_25_and_30_hz(num_taps: int, cutoff_hz: float) -> None:
    taps = design_lowpass(num_taps, cutoff_hz, RATE_HZ)
    assert len(taps) == num_taps
    np.testing.assert_allclose(taps, taps[::-1])               # linear phase
    grid = np.linspace(0.0, 50.0, 5001)
    gain = response(taps, grid)
    assert gain[0] == pytest.approx(1.0, abs=1e-12)            # a constant velocity passes
    assert response(taps, np.array([cutoff_hz]))[0] == pytest.approx(HALF_POWER, abs=1e-6)
    below = gain < HALF_POWER
    first = int(np.argmax(below))
    # Interpolate the single -3 dB crossing between the grid points around it.
    f0, f1, g0, g1 = grid[first - 1], grid[first], gain[first - 1], gain[first]
    crossing = f0 + (g0 - HALF_POWER) / (g0 - g1) * (f1 - f0)
    assert 25.0 - 1e-3 <= crossing <= 30.0 + 1e-3
    assert np.all(below[first:])                               # stays below after it
    assert np.all(np.diff(gain[:first]) < 0.0)                 # monotone pass band, no ripple


def test_default_filter_attenuates_the_nyquist_band() -> None:
    taps = design_lowpass(7, 27.5, RATE_HZ)
    assert response(taps, np.array([50.0]))[0] < 0.25           # quantisation noise lives here


def test_design_refuses_impossible_filters() -> None:
    with pytest.raises(ValueError):
        design_lowpass(6, 27.5, RATE_HZ)      # even: no integer group delay
    with pytest.raises(ValueError):
        design_lowpass(7, 60.0, RATE_HZ)      # above Nyquist


def test_constant_velocity_is_exact() -> None:
    estimator = VelocityEstimator(design_lowpass(7, 27.5, RATE_HZ), RATE_HZ)
    outputs = [estimator.update(0.1 + 0.02 * k) for k in range(20)]
    assert math.isnan(outputs[0])
    np.testing.assert_allclose(outputs[1:], 0.02 * RATE_HZ, rtol=1e-12)


def test_dropped_samples_divide_by_the_real_interval() -> None:
    estimator = VelocityEstimator(design_lowpass(7, 27.5, RATE_HZ), RATE_HZ)
    for k in range(10):
        estimator.update(0.03 * k)
    # Frames 10 and 11 lost: the next angle comes three periods later.
    assert estimator.update(0.03 * 12, periods=3) == pytest.approx(3.0)


def test_sinusoid_gain_and_lag_match_the_difference_and_filter_responses() -> None:
    # Steady state of a 10 Hz sinusoid: amplitude A w |D(f)| |H(f)|, where the backward
    # difference has |D| = sin(w T / 2) / (w T / 2), and a lag of delay_samples periods.
    num_taps, f = 7, 10.0
    taps = design_lowpass(num_taps, 27.5, RATE_HZ)
    estimator = VelocityEstimator(taps, RATE_HZ)
    w, period = 2.0 * math.pi * f, 1.0 / RATE_HZ
    t = np.arange(200) * period
    estimate = np.array([estimator.update(0.5 * math.sin(w * x)) for x in t])[50:]
    half = w * period / 2.0
    amplitude = 0.5 * w * (math.sin(half) / half) * response(taps, np.array([f]))[0]
    lag = delay_samples(num_taps) * period
    expected = amplitude * np.cos(w * (t[50:] - lag))
    np.testing.assert_allclose(estimate, expected, atol=1e-9)


def test_nan_resets_and_recovers() -> None:
    estimator = VelocityEstimator(design_lowpass(7, 27.5, RATE_HZ), RATE_HZ)
    for k in range(10):
        estimator.update(0.01 * k)
    assert math.isnan(estimator.update(math.nan))
    assert math.isnan(estimator.update(0.5))                 # no difference yet
    assert estimator.update(0.51) == pytest.approx(1.0)      # first difference, unsmoothed


def test_velocity_error_on_the_sit_down_trajectory(capsys: pytest.CaptureFixture) -> None:
    error = velocity_error()
    with capsys.disabled():
        print(f"\nsit-down knee (peak {math.degrees(error['peak_velocity']):.1f} deg/s): "
              f"error rms {math.degrees(error['rms']):.3f} deg/s, max "
              f"{math.degrees(error['max']):.3f} deg/s; after the "
              f"{error['delay_s'] * 1e3:.0f} ms delay: rms "
              f"{math.degrees(error['rms_delayed']):.3f} deg/s, max "
              f"{math.degrees(error['max_delayed']):.3f} deg/s")
    # Requirement: once its documented delay is accounted for, the estimate is within 1 % of
    # the peak velocity. Without it, the error is that of a 35 ms lag (at most the peak
    # acceleration times the delay), far larger, which is what the delay figure warns about.
    assert error['max_delayed'] < 0.01 * error['peak_velocity']
    peak_acceleration = 5.7735 * (math.pi / 2.0) / 1.5 ** 2   # minimum jerk: 10/sqrt(3) D/T^2
    assert error['max'] <= peak_acceleration * error['delay_s'] * 1.05
    assert error['max'] > 10.0 * error['max_delayed']
