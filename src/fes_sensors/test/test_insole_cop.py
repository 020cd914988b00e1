"""Centre of pressure of an insole."""

import math

from fes_sensors.insole_cop import centre_of_pressure
import pytest

X = [0.02, 0.17, 0.16]
Y = [0.0, 0.03, -0.03]


def test_weighted_mean_of_the_cells() -> None:
    load = centre_of_pressure([100.0, 50.0, 50.0], X, Y, min_load_n=20.0)
    assert load.force_n == pytest.approx(200.0)
    assert load.cop_x_m == pytest.approx((100 * 0.02 + 50 * 0.17 + 50 * 0.16) / 200)
    assert load.cop_y_m == pytest.approx(0.0)


def test_all_load_on_one_cell_puts_the_centre_on_it() -> None:
    load = centre_of_pressure([0.0, 300.0, 0.0], X, Y, min_load_n=20.0)
    assert (load.cop_x_m, load.cop_y_m) == pytest.approx((0.17, 0.03))


def test_unloaded_foot_has_no_centre_and_noise_below_zero_counts_as_zero() -> None:
    load = centre_of_pressure([5.0, 5.0, -3.0], X, Y, min_load_n=20.0)
    assert load.force_n == pytest.approx(10.0)
    assert math.isnan(load.cop_x_m) and math.isnan(load.cop_y_m)


def test_nan_cell_makes_the_foot_not_measured() -> None:
    load = centre_of_pressure([100.0, math.nan, 50.0], X, Y, min_load_n=20.0)
    assert math.isnan(load.force_n) and math.isnan(load.cop_x_m)
