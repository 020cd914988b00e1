"""On/Off (002 II.D.1): switching line, On and Off regions, release and unlock pulse, by hand."""

from fes_control.controllers.onoff import ONOFF_SPECS, OnOffSitDown, switching_line_deg_s
from fes_control.controllers.params import ControllerConfigError
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, SIT_DOWN
import pytest

SIT = {'unlock_knee_deg': 10.0, 'seat_knee_deg': 70.0, 'ramp_down_s': 0.4}
PARAMS = {spec.name: spec.default for spec in ONOFF_SPECS}  # Fig. 4: Ox 100 deg, gradient -2


def make_law(**changes: float) -> OnOffSitDown:
    law = OnOffSitDown(SIT, {**PARAMS, **changes})
    law.reset({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    return law


def test_switching_line_of_fig_4() -> None:
    assert PARAMS['ox_deg'] == 100.0 and PARAMS['gradient_1_s'] == -2.0
    assert switching_line_deg_s(100.0, 100.0, -2.0) == pytest.approx(0.0)
    assert switching_line_deg_s(30.0, 100.0, -2.0) == pytest.approx(140.0)  # -2 * (30 - 100)
    assert switching_line_deg_s(60.0, 90.0, -1.8) == pytest.approx(54.0)   # -1.8 * (60 - 90)


@pytest.mark.parametrize('knee, velocity, quadriceps', [
    (30.0, 150.0, 320.0),   # above the line (140 deg/s at 30 deg): On
    (30.0, 140.0, 320.0),   # on the line: On
    (30.0, 139.0, 0.0),     # below: Off
    (60.0, 81.0, 320.0),    # line at 60 deg: 80 deg/s
    (60.0, 79.0, 0.0),
    (27.0, 146.0, 320.0),   # 002 Fig. 4: the trajectory meets the line near 27 deg
])
def test_on_and_off_regions(knee: float, velocity: float, quadriceps: float) -> None:
    law = make_law()
    law.step(0.0, 12.0, 0.0)
    assert law.stage == BUCKLE2
    levels = law.step(2.0, knee, velocity)
    assert levels['quadriceps'] == pytest.approx(quadriceps)
    assert levels['hamstrings'] == 0.0 and levels['gluteal'] == 0.0  # gluteal ramp over at 2 s


def test_off_and_on_levels_are_parameters() -> None:
    law = make_law(quadriceps_on_us=280.0, quadriceps_off_us=40.0)
    law.step(0.0, 12.0, 0.0)
    assert law.step(0.1, 30.0, 150.0)['quadriceps'] == pytest.approx(280.0)
    assert law.step(0.2, 30.0, 100.0)['quadriceps'] == pytest.approx(40.0)


def test_release_ramp_and_optional_hamstrings_unlock() -> None:
    law = make_law(release_s=0.2, hamstrings_unlock_s=0.3, hamstrings_unlock_us=250.0,
                   gluteal_ramp_s=1.0)
    levels = law.step(0.1, 2.0, 0.0)
    assert law.stage == BUCKLE1
    # Quadriceps 300 -> 0 over 0.2 s, gluteal 250 -> 0 over 1 s, hamstrings pulse for 0.3 s.
    assert levels == pytest.approx({'quadriceps': 150.0, 'hamstrings': 250.0, 'gluteal': 225.0})
    later = law.step(0.5, 4.0, 0.0)
    assert later == pytest.approx({'quadriceps': 0.0, 'hamstrings': 0.0, 'gluteal': 125.0})


def test_no_unlock_pulse_by_default() -> None:
    law = make_law()
    assert PARAMS['hamstrings_unlock_s'] == 0.0
    assert law.step(0.05, 2.0, 0.0)['hamstrings'] == 0.0


def test_exit_at_the_seat_angle_ramps_to_zero() -> None:
    law = make_law()  # C at the seat angle (70 deg here): the shared SitDown ramp
    law.step(0.0, 12.0, 0.0)
    law.step(2.0, 50.0, 120.0)          # On: line at 50 deg is 100 deg/s
    law.step(2.01, 70.0, 120.0)         # point C: SitDown from quadriceps 320
    assert law.stage == SIT_DOWN
    assert law.step(2.11, 75.0, 100.0)['quadriceps'] == pytest.approx(320.0 * 0.75)
    assert law.step(2.5, 80.0, 10.0)['quadriceps'] == pytest.approx(0.0)


def test_off_level_above_on_level_is_refused_by_name() -> None:
    with pytest.raises(ControllerConfigError) as error:
        OnOffSitDown(SIT, {**PARAMS, 'quadriceps_off_us': 330.0}, 'right')
    assert error.value.name == 'onoff.right.quadriceps_off_us'


def test_exit_at_c_switches_off_by_default() -> None:
    law = OnOffSitDown({**SIT, 'seat_knee_deg': 80.0}, {**PARAMS, 'exit_knee_deg': 70.0})
    law.reset({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    law.step(0.0, 12.0, 0.0)
    assert law.step(2.0, 60.0, 100.0)['quadriceps'] == pytest.approx(320.0)   # On
    off = law.step(2.01, 70.0, 100.0)                                           # C: off at once
    assert law.stage == BUCKLE2
    assert off == {'quadriceps': 0.0, 'hamstrings': 0.0, 'gluteal': 0.0}
    assert law.step(2.02, 72.0, 200.0)['quadriceps'] == 0.0                    # no more On


def test_exit_at_c_before_the_seat_angle_ramps_down_while_still_in_buckle2() -> None:
    law = OnOffSitDown({**SIT, 'seat_knee_deg': 80.0},
                       {**PARAMS, 'exit_knee_deg': 70.0, 'exit_ramp_s': 0.4})
    law.reset({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    law.step(0.0, 12.0, 0.0)
    law.step(2.0, 60.0, 100.0)          # On (line 80 deg/s at 60 deg): quadriceps 320
    law.step(2.01, 70.0, 10.0)          # C reached: ramp from (320, 0, 0) over 0.4 s
    assert law.stage == BUCKLE2
    assert law.step(2.11, 72.0, 10.0)['quadriceps'] == pytest.approx(240.0)
    assert law.step(2.21, 74.0, 200.0)['quadriceps'] == pytest.approx(160.0)  # no more On
    assert law.step(2.5, 78.0, 50.0)['quadriceps'] == pytest.approx(0.0)


def test_exit_beyond_the_seat_angle_is_refused() -> None:
    with pytest.raises(ControllerConfigError) as error:
        OnOffSitDown({**SIT, 'seat_knee_deg': 80.0}, {**PARAMS, 'exit_knee_deg': 85.0}, 'left')
    assert error.value.name == 'onoff.left.exit_knee_deg'
