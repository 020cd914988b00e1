"""ONZOFF (002 II.D.2): switching curve, ON / ZONE / OFF regions, Buckle1, SitDown, by hand."""

import math

from fes_control.controllers.factory import load_config, make_channel_map, make_sit_down
from fes_control.controllers.onzoff import ONZOFF_SPECS, zone_bounds_deg_s
from fes_control.controllers.onzoff import OnZoffSitDown, switching_curve_deg_s
from fes_control.controllers.params import ControllerConfigError
from fes_control.controllers.phases import BUCKLE1, BUCKLE2
from fes_control.controllers.sit_down import SIT_DOWN_SPECS
import pytest

# Fig. 7 of 002: Ox = -10 and 100 deg, maximum velocity 120 deg/s, zone width 70 deg/s, 10-80 deg.
SIT = {'unlock_knee_deg': 10.0, 'seat_knee_deg': 80.0, 'ramp_down_s': 0.5}
PARAMS = {spec.name: spec.default for spec in ONZOFF_SPECS}


def make_law(**changes: float) -> OnZoffSitDown:
    law = OnZoffSitDown(SIT, {**PARAMS, **changes})
    law.reset({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    return law


def in_buckle2(law: OnZoffSitDown) -> OnZoffSitDown:
    law.step(0.0, 12.0, 0.0)  # past the unlock angle A = 10 deg
    assert law.stage == BUCKLE2
    return law


def test_defaults_are_the_values_of_fig_7() -> None:
    assert PARAMS['max_velocity_deg_s'] == 120.0
    assert PARAMS['ox_low_deg'] == -10.0 and PARAMS['ox_high_deg'] == 100.0
    assert PARAMS['zone_width_deg_s'] == 70.0
    assert PARAMS['quadriceps_max_us'] == 320.0 and PARAMS['hamstrings_max_us'] == 250.0
    assert PARAMS['gluteal_us'] == 250.0


def test_switching_curve_through_its_three_points() -> None:
    assert switching_curve_deg_s(-10.0, 120.0, -10.0, 100.0) == pytest.approx(0.0)
    assert switching_curve_deg_s(100.0, 120.0, -10.0, 100.0) == pytest.approx(0.0)
    assert switching_curve_deg_s(45.0, 120.0, -10.0, 100.0) == pytest.approx(120.0)
    # 4 C (theta - D)(E - theta) / (E - D)^2 at theta = 10: 4 * 120 * 20 * 90 / 110^2.
    assert switching_curve_deg_s(10.0, 120.0, -10.0, 100.0) == pytest.approx(864000 / 12100)


def test_zone_lies_below_the_curve_by_default_and_moves_with_the_fraction() -> None:
    assert zone_bounds_deg_s(45.0, PARAMS) == pytest.approx((50.0, 120.0))
    centred = {**PARAMS, 'zone_above_fraction': 0.5}
    assert zone_bounds_deg_s(45.0, centred) == pytest.approx((85.0, 155.0))
    above = {**PARAMS, 'zone_above_fraction': 1.0}
    assert zone_bounds_deg_s(45.0, above) == pytest.approx((120.0, 190.0))


@pytest.mark.parametrize('velocity, quadriceps, hamstrings', [
    (130.0, 320.0, 0.0),      # above the zone: ON
    (120.0, 320.0, 0.0),      # on the upper bound: ON
    (85.0, 160.0, 125.0),     # half way into the zone: (85 - 50) / 70 = 0.5
    (102.5, 240.0, 62.5),     # (102.5 - 50) / 70 = 0.75: 0.75 * 320, 250 - 0.75 * 250
    (50.0, 0.0, 250.0),       # on the lower bound: OFF
    (-20.0, 0.0, 250.0),      # knee extending: OFF
])
def test_on_zone_off_at_45_deg(velocity: float, quadriceps: float, hamstrings: float) -> None:
    law = in_buckle2(make_law())
    levels = law.step(0.1, 45.0, velocity)
    assert levels['quadriceps'] == pytest.approx(quadriceps)
    assert levels['hamstrings'] == pytest.approx(hamstrings)
    assert levels['gluteal'] == pytest.approx(250.0)


def test_zone_at_another_angle_follows_the_curve() -> None:
    # At 20 deg the curve is 4 * 120 * 30 * 80 / 12100 = 95.2066 deg/s; zone [25.2066, 95.2066].
    curve = 4 * 120 * 30 * 80 / 12100
    law = in_buckle2(make_law())
    levels = law.step(0.1, 20.0, curve - 35.0)
    assert levels['quadriceps'] == pytest.approx(160.0)
    assert law.step(0.2, 20.0, curve + 1.0)['quadriceps'] == pytest.approx(320.0)
    assert law.step(0.3, 20.0, curve - 71.0)['quadriceps'] == pytest.approx(0.0)


def test_nonzero_minimum_levels_grade_between_min_and_max() -> None:
    law = in_buckle2(make_law(quadriceps_min_us=100.0, hamstrings_min_us=50.0))
    levels = law.step(0.1, 45.0, 85.0)  # s = 0.5
    assert levels['quadriceps'] == pytest.approx(100.0 + 0.5 * 220.0)
    assert levels['hamstrings'] == pytest.approx(250.0 - 0.5 * 200.0)


def test_buckle1_ramps_then_holds_until_the_unlock_angle() -> None:
    law = make_law(buckle1_ramp_s=0.5)
    quarter = law.step(0.25, 2.0, 5.0)
    assert law.stage == BUCKLE1
    assert quarter == pytest.approx({'quadriceps': 150.0, 'hamstrings': 125.0, 'gluteal': 250.0})
    held = law.step(2.0, 9.9, 5.0)
    assert law.stage == BUCKLE1
    assert held == pytest.approx({'quadriceps': 0.0, 'hamstrings': 250.0, 'gluteal': 250.0})
    law.step(2.01, 10.0, 30.0)
    assert law.stage == BUCKLE2


def test_stages_are_latched() -> None:
    law = in_buckle2(make_law())
    law.step(0.1, 5.0, -10.0)  # back below A: stays in Buckle2
    assert law.stage == BUCKLE2


def test_sit_down_ramp_by_hand() -> None:
    law = in_buckle2(make_law())
    law.step(1.0, 45.0, 85.0)  # quadriceps 160, hamstrings 125, gluteal 250
    law.step(1.1, 80.0, 85.0)  # SitDown entered: ramp from (160, 125, 250) over 0.5 s
    quarter = law.step(1.1 + 0.125, 82.0, 85.0)
    assert quarter == pytest.approx({'quadriceps': 120.0, 'hamstrings': 93.75, 'gluteal': 187.5})
    done = law.step(1.7, 85.0, 10.0)
    assert done == pytest.approx({'quadriceps': 0.0, 'hamstrings': 0.0, 'gluteal': 0.0})


def test_each_leg_has_its_own_parameters() -> None:
    cfg = load_config({'onzoff.right.zone_width_deg_s': 35.0,
                       'sit_down.right.unlock_knee_deg': 5.0})
    controller = make_sit_down(cfg, make_channel_map(cfg), 'onzoff')
    controller.handover({})
    angles = {'knee_left': math.radians(45.0), 'knee_right': math.radians(45.0)}
    velocities = {'knee_left': math.radians(85.0), 'knee_right': math.radians(85.0)}
    controller.step(0.0, {'knee_left': math.radians(12.0), 'knee_right': math.radians(12.0)},
                    velocities)
    pulse_width, current = controller.step(0.1, angles, velocities)
    # Left: zone [50, 120], s = 0.5. Right: zone [85, 120], s = 0: OFF.
    assert pulse_width[0] == pytest.approx(160.0) and pulse_width[1] == pytest.approx(125.0)
    assert pulse_width[4] == pytest.approx(0.0) and pulse_width[5] == pytest.approx(250.0)
    assert current[0] == pytest.approx(110.0) and current[4] == pytest.approx(0.0)


def test_right_leg_unlocks_on_its_own_angle() -> None:
    cfg = load_config({'sit_down.right.unlock_knee_deg': 5.0})
    controller = make_sit_down(cfg, make_channel_map(cfg), 'onzoff')
    controller.handover({})
    seven = math.radians(7.0)
    controller.step(0.0, {'knee_left': seven, 'knee_right': seven},
                    {'knee_left': 0.0, 'knee_right': 0.0})
    assert controller.laws['left'].stage == BUCKLE1
    assert controller.laws['right'].stage == BUCKLE2
    assert controller.phase == BUCKLE1


@pytest.mark.parametrize('values, name', [
    ({'onzoff.left.zone_width_deg_s': 500.0}, 'onzoff.left.zone_width_deg_s'),
    ({'onzoff.right.max_velocity_deg_s': float('nan')}, 'onzoff.right.max_velocity_deg_s'),
    ({'onzoff.left.zone_widht_deg_s': 50.0}, 'onzoff.left.zone_widht_deg_s'),
    ({'onzoff.left.ox_low_deg': 20.0}, 'sit_down.left.unlock_knee_deg'),
    ({'onzoff.left.quadriceps_min_us': 400.0}, 'onzoff.left.quadriceps_min_us'),
    ({'sit_down.right.seat_knee_deg': 60.0, 'sit_down.right.unlock_knee_deg': 30.0,
      'onzoff.right.ox_high_deg': 60.0}, 'sit_down.right.seat_knee_deg'),
    ({'onzoff.left.gluteal_us': 'high'}, 'onzoff.left.gluteal_us'),
])
def test_bad_parameters_fail_with_their_name(values: dict, name: str) -> None:
    with pytest.raises(ControllerConfigError) as error:
        cfg = load_config(values)
        make_sit_down(cfg, make_channel_map(cfg), 'onzoff')
    assert error.value.name == name
    assert name in str(error.value)


def test_sit_down_specs_cover_the_paper_ranges() -> None:
    specs = {spec.name: spec for spec in SIT_DOWN_SPECS}
    assert specs['unlock_knee_deg'].low <= 0.0 and specs['unlock_knee_deg'].high >= 10.0
    assert specs['seat_knee_deg'].low <= 70.0 and specs['seat_knee_deg'].high >= 90.0


def test_a_knee_pushed_back_above_the_unlock_angle_is_judged_at_a() -> None:
    law = in_buckle2(make_law())
    # At -5 deg the raw curve would be 4 * 120 * 5 * 105 / 12100 = 20.8 deg/s, putting zero
    # velocity inside the zone (quadriceps on). Judged at A = 10 deg (curve 71.4, zone
    # [1.4, 71.4] deg/s), zero velocity is OFF.
    assert law.step(0.1, -5.0, 0.0) == pytest.approx(
        {'quadriceps': 0.0, 'hamstrings': 250.0, 'gluteal': 250.0})
    assert law.stage == BUCKLE2
