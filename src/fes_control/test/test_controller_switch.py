"""The phase switch: one active source, bumpless hand-over, and the fault fallbacks by phase."""

import math

from fes_control.controllers.factory import load_config
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, ESTOP, FAULT, SIT_DOWN, SITTING
from fes_control.controllers.phases import STANDING, STANDING_UP
from fes_control.controllers.switch import PhaseSwitch
import numpy as np
import pytest

NAN = {'knee_left': math.nan, 'knee_right': math.nan}


def sample(knee_deg: float, velocity_deg_s: float = 0.0) -> tuple:
    angle, velocity = math.radians(knee_deg), math.radians(velocity_deg_s)
    return ({'knee_left': angle, 'knee_right': angle},
            {'knee_left': velocity, 'knee_right': velocity})


def standing_switch(**values: object) -> PhaseSwitch:
    switch = PhaseSwitch(load_config({'stand_up.left.ramp_time_s': 1.0,
                                      'stand_up.right.ramp_time_s': 1.0,
                                      'stand_up.left.gluteal_ramp_start_s': 0.5,
                                      'stand_up.right.gluteal_ramp_start_s': 0.5, **values}))
    switch.set_phase(STANDING_UP, SITTING)
    switch.step(0.0, *sample(90.0))
    switch.step(2.0, *sample(5.0))  # ramp over: quadriceps 320, gluteal 250
    switch.set_phase(STANDING, STANDING_UP)
    return switch


@pytest.mark.parametrize('phase, previous, name', [
    (SITTING, SITTING, 'idle'), (STANDING_UP, SITTING, 'stand_up_ramp'),
    (STANDING, STANDING_UP, 'pid'), (BUCKLE1, STANDING, 'onzoff'), (BUCKLE2, BUCKLE1, 'onzoff'),
    (SIT_DOWN, BUCKLE2, 'onzoff'), (FAULT, STANDING, 'fault_hold'),
    (FAULT, STANDING_UP, 'fault_hold'), (FAULT, BUCKLE2, 'fault_ramp_down'),
    (FAULT, FAULT, 'fault_ramp_down'), (FAULT, SITTING, 'idle'), (ESTOP, STANDING, 'idle'),
])
def test_one_controller_per_phase(phase: int, previous: int, name: str) -> None:
    switch = PhaseSwitch(load_config({}))
    switch.set_phase(phase, previous)
    assert switch.active.name == name


def test_stimulator_fault_gives_zero_even_while_standing() -> None:
    switch = standing_switch()
    switch.set_phase(FAULT, STANDING, stimulator_blocked=True)
    pulse_width, current = switch.step(3.0, *sample(5.0))
    assert not pulse_width.any() and not current.any()


def test_hand_over_to_the_standing_pid_is_bumpless() -> None:
    switch = standing_switch()
    pulse_width, _ = switch.step(2.01, *sample(5.0))  # PID at its set point: the hand-over level
    assert pulse_width[0] == pytest.approx(320.0) and pulse_width[2] == pytest.approx(250.0)


def test_hand_over_to_buckle1_starts_the_ramp_from_the_standing_levels() -> None:
    switch = standing_switch(**{'onzoff.left.buckle1_ramp_s': 0.5,
                                'onzoff.right.buckle1_ramp_s': 0.5})
    switch.step(2.5, *sample(5.0))
    switch.set_phase(BUCKLE1, STANDING)
    first, _ = switch.step(3.0, *sample(5.0))
    assert first[0] == pytest.approx(320.0) and first[1] == pytest.approx(0.0)
    quarter, _ = switch.step(3.125, *sample(5.0))
    assert quarter[0] == pytest.approx(240.0) and quarter[1] == pytest.approx(62.5)
    assert switch.active.name == 'onzoff'
    switch.set_phase(BUCKLE2, BUCKLE1)  # same controller through the sub-phases: no restart
    assert switch.step(3.25, *sample(5.0))[0][0] == pytest.approx(160.0)


def test_fault_while_standing_holds_the_last_standing_output_without_a_knee() -> None:
    switch = standing_switch()
    standing_output, _ = switch.step(2.5, *sample(5.0))
    switch.set_phase(FAULT, STANDING)
    for t in (2.6, 5.0, 60.0):
        held, current = switch.step(t, NAN, NAN)
        np.testing.assert_allclose(held, standing_output)
        assert current[0] == pytest.approx(110.0)


def test_fault_while_sitting_down_ramps_down_without_a_knee() -> None:
    switch = standing_switch(fallback_ramp_down_s=1.0)
    switch.set_phase(BUCKLE1, STANDING)
    switch.step(3.0, *sample(5.0))
    switch.step(4.0, *sample(12.0))          # Buckle1 ramp done: quadriceps 0, hamstrings 250
    switch.step(4.1, *sample(45.0, 85.0))    # Buckle2, ZONE at s = 0.5: (160, 125, 250)
    switch.set_phase(FAULT, BUCKLE2)
    start, _ = switch.step(4.2, NAN, NAN)
    np.testing.assert_allclose(start[:3], [160.0, 125.0, 250.0])
    half, _ = switch.step(4.7, NAN, NAN)
    np.testing.assert_allclose(half[:3], [80.0, 62.5, 125.0])
    assert not switch.step(5.2, NAN, NAN)[0].any()


def test_estop_is_zero_at_once() -> None:
    switch = standing_switch()
    switch.set_phase(ESTOP, STANDING)
    assert not switch.step(2.5, *sample(5.0))[0].any()


def test_closed_loop_controllers_refuse_a_nan_knee() -> None:
    switch = standing_switch()
    with pytest.raises(ValueError, match='knee_left'):
        switch.step(2.5, NAN, NAN)
