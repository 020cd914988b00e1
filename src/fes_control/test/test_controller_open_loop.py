"""The open-loop patterns of 002 II.D: standing-up ramp with the gluteal ramp, sit-down ramp."""

from fes_control.controllers.factory import load_config
from fes_control.controllers.open_loop import STAND_UP_SPECS, StandUpRamp
from fes_control.controllers.params import ControllerConfigError
from fes_control.controllers.phases import BUCKLE2
from fes_control.controllers.sit_down import OpenLoopSitDown
import pytest

STAND_UP = {spec.name: spec.default for spec in STAND_UP_SPECS}


def stand_up(**changes: float) -> StandUpRamp:
    law = StandUpRamp({**STAND_UP, **changes})
    law.reset({'quadriceps': 0.0, 'hamstrings': 40.0, 'gluteal': 0.0})
    return law


@pytest.mark.parametrize('elapsed, quadriceps, gluteal, hamstrings', [
    (0.0, 0.0, 0.0, 40.0),
    (0.5, 80.0, 0.0, 30.0),      # 320 * 0.5 / 2; gluteal not started; 40 * (1 - 0.25)
    (1.0, 160.0, 0.0, 20.0),
    (1.5, 240.0, 125.0, 10.0),   # gluteal: 250 * (1.5 - 1) / (2 - 1)
    (2.0, 320.0, 250.0, 0.0),
    (5.0, 320.0, 250.0, 0.0),    # held at the maximum
])
def test_stand_up_ramp_by_hand(elapsed: float, quadriceps: float, gluteal: float,
                               hamstrings: float) -> None:
    levels = stand_up().step(elapsed, 90.0, 0.0)
    assert levels == pytest.approx({'quadriceps': quadriceps, 'gluteal': gluteal,
                                    'hamstrings': hamstrings})


def test_stand_up_ramp_starts_from_the_hand_over_level() -> None:
    law = StandUpRamp(STAND_UP)
    law.reset({'quadriceps': 120.0, 'hamstrings': 0.0, 'gluteal': 0.0})
    assert law.step(1.0, 90.0, 0.0)['quadriceps'] == pytest.approx(120.0 + 200.0 * 0.5)


def test_gluteal_ramp_must_start_before_the_end() -> None:
    with pytest.raises(ControllerConfigError) as error:
        StandUpRamp({**STAND_UP, 'gluteal_ramp_start_s': 2.0}, 'right')
    assert error.value.name == 'stand_up.right.gluteal_ramp_start_s'


def test_open_loop_sit_down_ignores_the_knee_state() -> None:
    cfg = load_config({'open_loop.left.ramp_time_s': 2.0})
    law = OpenLoopSitDown(cfg.groups['sit_down']['left'], cfg.groups['open_loop']['left'])
    law.reset({'quadriceps': 320.0, 'hamstrings': 0.0, 'gluteal': 250.0})
    assert law.step(0.5, 5.0, 0.0) == pytest.approx(
        {'quadriceps': 240.0, 'hamstrings': 0.0, 'gluteal': 187.5})
    fast = law.step(1.0, 40.0, 200.0)  # in Buckle2, falling fast: still the ramp
    assert law.stage == BUCKLE2
    assert fast == pytest.approx({'quadriceps': 160.0, 'hamstrings': 0.0, 'gluteal': 125.0})
    assert law.step(1.0, 40.0, 0.0) == fast
