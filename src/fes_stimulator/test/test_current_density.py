"""Rms current density: the closed form against a numerically integrated pulse train."""

import math

from fes_stimulator.current_density import current_density_ma_cm2, rms_current_ma
import pytest


def sampled_rms(current_ma: float, width_us: int, frequency_hz: float, pulses: int) -> float:
    """Rms over one period of +I/-I phases sampled every microsecond (gap = one width)."""
    period_us = int(round(1e6 / frequency_hz))
    samples = [0.0] * period_us
    for k in range(pulses):
        start = k * 4 * width_us
        for i in range(width_us):
            samples[start + i] = current_ma
            samples[start + width_us + i] = -current_ma
    return math.sqrt(sum(s * s for s in samples) / period_us)


@pytest.mark.parametrize('current, width, frequency, pulses', [
    (110.0, 320, 20.0, 1), (60.0, 500, 50.0, 1), (126.0, 200, 25.0, 2), (30.0, 100, 40.0, 3)])
def test_rms_matches_numerical_integration(current, width, frequency, pulses) -> None:
    expected = sampled_rms(current, width, frequency, pulses)
    assert rms_current_ma(current, width, frequency, pulses) == pytest.approx(expected, rel=1e-9)


def test_density_and_warning_level() -> None:
    # 126 mA, 500 us, 100 Hz: duty 0.1, rms 39.84 mA; over 10 cm^2 about 4 mA/cm^2 (> 2).
    density = current_density_ma_cm2([126.0, 0.0], [500.0, 300.0], 100.0, [10.0, 50.0])
    assert density[0] == pytest.approx(126.0 * math.sqrt(0.1) / 10.0)
    assert density[0] > 2.0 and density[1] == 0.0


def test_impossible_duty_is_refused() -> None:
    with pytest.raises(ValueError, match='duty'):
        rms_current_ma(10.0, 500.0, 1001.0)
