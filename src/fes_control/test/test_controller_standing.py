"""Standing: the knee PID (anti-wind-up, bumpless start) and the Knee Extension Controller."""

from fes_control.controllers.params import ControllerConfigError
from fes_control.controllers.standing import KEC_SPECS, KneeExtensionController, KneePid
from fes_control.controllers.standing import PID_SPECS
import pytest

PID = {**{spec.name: spec.default for spec in PID_SPECS},
       'knee_setpoint_deg': 5.0, 'kp_us_per_deg': 8.0, 'ki_us_per_deg_s': 4.0,
       'kd_us_s_per_deg': 0.5, 'quadriceps_base_us': 250.0, 'quadriceps_min_us': 150.0,
       'quadriceps_max_us': 320.0, 'gluteal_us': 250.0}
KEC = {**{spec.name: spec.default for spec in KEC_SPECS},
       'flexion_threshold_deg': 10.0, 'hysteresis_deg': 3.0, 'quadriceps_low_us': 250.0,
       'quadriceps_high_us': 320.0, 'gluteal_us': 250.0}


def test_pid_starts_bumpless_from_the_hand_over_level() -> None:
    pid = KneePid(PID)
    pid.reset({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    first = pid.step(0.0, 5.0, 0.0)
    # Zero error: 250 + 4 * I = 300, so I = 12.5 deg s.
    assert first == pytest.approx({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    assert pid.integral == pytest.approx(12.5)


def test_pid_integrates_and_adds_p_and_d() -> None:
    pid = KneePid(PID)
    pid.reset({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    pid.step(0.0, 5.0, 0.0)
    # e = 1 deg over 0.1 s: I = 12.6; 250 + 8 * 1 + 0.5 * 0 + 4 * 12.6 = 308.4.
    assert pid.step(0.1, 6.0, 0.0)['quadriceps'] == pytest.approx(308.4)
    # e = -2 deg, knee extending at -4 deg/s: I = 12.6 - 0.2 = 12.4;
    # 250 - 16 - 2 + 49.6 = 281.6.
    assert pid.step(0.2, 3.0, -4.0)['quadriceps'] == pytest.approx(281.6)


def test_pid_does_not_wind_up_while_saturated() -> None:
    pid = KneePid(PID)
    pid.reset({'quadriceps': 300.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    pid.step(0.0, 5.0, 0.0)
    # e = 2, velocity 10: 250 + 16 + 5 + 50 = 321 >= 320: clamped, integral frozen.
    assert pid.step(0.1, 7.0, 10.0)['quadriceps'] == pytest.approx(320.0)
    assert pid.integral == pytest.approx(12.5)
    assert pid.step(0.2, 5.0, 0.0)['quadriceps'] == pytest.approx(300.0)


def test_pid_clamps_at_the_minimum() -> None:
    pid = KneePid(PID)
    pid.reset({'quadriceps': 150.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    pid.step(0.0, 5.0, 0.0)  # I = (150 - 250) / 4 = -25
    assert pid.step(0.1, -5.0, -10.0)['quadriceps'] == pytest.approx(150.0)
    assert pid.integral == pytest.approx(-25.0)


def test_pid_limits_must_be_ordered() -> None:
    with pytest.raises(ControllerConfigError) as error:
        KneePid({**PID, 'quadriceps_min_us': 330.0}, 'left')
    assert error.value.name == 'pid.left.quadriceps_max_us'


def test_kec_switches_with_hysteresis() -> None:
    kec = KneeExtensionController(KEC)
    kec.reset({'quadriceps': 320.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    sequence = [(8.0, 320.0),   # starts high (hand-over from standing up), inside the band
                (7.0, 250.0),   # at threshold - hysteresis: low
                (9.9, 250.0),   # inside the band: stays low
                (10.0, 320.0),  # at the threshold: high
                (7.5, 320.0),   # inside the band: stays high
                (6.0, 250.0)]
    for knee, expected in sequence:
        levels = kec.step(0.0, knee, 0.0)
        assert levels['quadriceps'] == expected, knee
        assert levels['gluteal'] == 250.0 and levels['hamstrings'] == 0.0
