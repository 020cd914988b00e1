"""Calibration from counts to SI units, and zeroing to the standing reference."""

import math

from fes_sensors.boards import BOARDS
from fes_sensors.calibration import Calibration, counts_in_range
import numpy as np
import pytest


def test_contract_defaults_map_the_count_range_onto_the_documented_si_range() -> None:
    # docs/contracts.md: 0..65535 over -pi..+pi; 0..4095 over 0..1000 N; -32768..32767 over
    # +-2000 deg/s (32767 = +2000); 0..4095 over -1000..+1000 N.
    expected = {'goniometer': (-math.pi, math.pi), 'insole': (0.0, 1000.0),
                'handle': (-1000.0, 1000.0)}
    for name, (low, high) in expected.items():
        spec = BOARDS[name]
        calibration = Calibration([spec.gain], [spec.offset], [1.0])
        assert calibration.apply([spec.count_min])[0] == pytest.approx(low)
        assert calibration.apply([spec.count_max])[0] == pytest.approx(high)
    gyro = BOARDS['gyro']
    calibration = Calibration([gyro.gain], [gyro.offset], [1.0])
    assert calibration.apply([32767])[0] == pytest.approx(math.radians(2000.0))


def test_value_is_sign_times_gain_counts_plus_offset() -> None:
    calibration = Calibration([0.5, 2.0], [1.0, -3.0], [-1.0, 1.0])
    np.testing.assert_allclose(calibration.apply([10, 4]), [-(0.5 * 10 + 1.0), 2.0 * 4 - 3.0])


def test_zero_makes_current_values_the_reference() -> None:
    calibration = Calibration([1.0, 1.0], [0.0, 0.0], [1.0, 1.0])
    calibration.set_zero(calibration.uncorrected([0.1, -0.2]), max_correction=0.5)
    np.testing.assert_allclose(calibration.apply([0.1, -0.2]), [0.0, 0.0])
    np.testing.assert_allclose(calibration.apply([1.1, 0.8]), [1.0, 1.0])
    calibration.clear_zero()
    np.testing.assert_allclose(calibration.apply([1.1, 0.8]), [1.1, 0.8])


def test_zero_refuses_large_corrections_and_nan_and_keeps_the_old_reference() -> None:
    calibration = Calibration([1.0, 1.0], [0.0, 0.0], [1.0, 1.0])
    calibration.set_zero([0.05, 0.05], max_correction=0.35)
    with pytest.raises(ValueError, match='channel 1'):
        calibration.set_zero([0.0, 1.2], max_correction=0.35)   # seated, not standing
    with pytest.raises(ValueError, match='not finite'):
        calibration.set_zero([math.nan, 0.0], max_correction=0.35)
    np.testing.assert_allclose(calibration.zero, [0.05, 0.05])


def test_nan_counts_give_nan_values() -> None:
    calibration = Calibration([1.0, 1.0], [0.0, 0.0], [1.0, 1.0])
    values = calibration.apply([math.nan, 3.0])
    assert math.isnan(values[0]) and values[1] == 3.0


@pytest.mark.parametrize('gains, offsets, signs', [
    ([1.0, 1.0], [0.0], [1.0, 1.0]),        # lengths differ
    ([0.0], [0.0], [1.0]),                  # zero gain loses the signal
    ([1.0], [0.0], [0.5]),                  # sign not +-1
    ([math.nan], [0.0], [1.0]),             # not finite
])
def test_bad_calibration_is_refused(gains: list, offsets: list, signs: list) -> None:
    with pytest.raises(ValueError):
        Calibration(gains, offsets, signs)


def test_counts_in_range_flags_what_the_adc_cannot_give() -> None:
    mask = counts_in_range([-1, 0, 4095, 4096, math.nan], 0, 4095)
    assert mask.tolist() == [False, True, True, False, False]
