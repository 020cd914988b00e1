"""The session controller (supervisor + phase controllers) behind the controller API."""

import math

from fes_control.controllers.factory import load_config
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, SIT_DOWN, SITTING, STANDING
from fes_control.controllers.phases import STANDING_UP
from fes_control.supervisor.session_controller import ScriptedRequest, SessionController
from fes_control.supervisor.state_machine import REQUEST_STAND_UP, supervisor_config
from fes_control.supervisor.state_machine import SupervisorConfig
import numpy as np


def knee_trajectory(t: float) -> float:
    """Return a sit-stand-sit knee angle, deg: seated, up over 1 s, standing, down over 2 s."""
    if t < 1.0:
        return 90.0
    if t < 2.0:
        return 90.0 - 87.0 * (t - 1.0)
    if t < 5.0:
        return 3.0
    return min(3.0 + 45.0 * (t - 5.0), 90.0)


def test_a_scripted_session_runs_through_every_phase_with_one_source_per_phase() -> None:
    cfg = load_config({})
    session = SessionController(cfg, SupervisorConfig(sit_down=cfg.groups['sit_down']),
                                [ScriptedRequest(1.0, REQUEST_STAND_UP)],
                                sit_after_standing_s=2.0)
    sources = {}
    peak = np.zeros(8)
    for i in range(1000):
        t = i * 0.01
        knee = knee_trajectory(t)
        velocity = (knee_trajectory(t + 0.01) - knee) / 0.01
        angles = {'knee_left': math.radians(knee), 'knee_right': math.radians(knee)}
        velocities = {'knee_left': math.radians(velocity), 'knee_right': math.radians(velocity)}
        pulse_width, _ = session.step(t, angles, velocities)
        peak = np.maximum(peak, pulse_width)
        # The output was computed in the phase of the previous sample (the graph's order).
        sources.setdefault(session.switch.phase, set()).add(session.source)
    phases = [item.phase for item in session.supervisor.transitions]
    assert phases == [STANDING_UP, STANDING, BUCKLE1, BUCKLE2, SIT_DOWN, SITTING]
    assert sources[STANDING_UP] == {'stand_up_ramp'}
    assert sources[STANDING] == {'pid'}
    assert sources[BUCKLE1] == sources[BUCKLE2] == sources[SIT_DOWN] == {'onzoff'}
    assert sources[SITTING] == {'idle'}
    assert session.phase == SITTING and not session.step(10.0, angles, velocities)[0].any()
    assert peak[0] <= 320.0 and peak[0] > 0.0


def test_a_session_can_start_standing_with_the_end_of_the_stand_up_ramp() -> None:
    cfg = load_config({})
    session = SessionController(cfg, SupervisorConfig(sit_down=cfg.groups['sit_down']),
                                sit_after_standing_s=0.5, start_standing=True)
    upright = {'knee_left': math.radians(5.0), 'knee_right': math.radians(5.0)}
    still = {'knee_left': 0.0, 'knee_right': 0.0}
    pulse_width, current = session.step(0.0, upright, still)
    assert session.phase == STANDING and session.source == 'pid'
    # The PID starts bumpless from the stand-up ramp's end: quadriceps 320, gluteal 250 us.
    assert list(pulse_width) == [320.0, 0.0, 250.0, 0.0, 320.0, 0.0, 250.0, 0.0]
    assert current[0] == 110.0 and current[1] == 0.0
    session.step(0.49, upright, still)
    assert session.phase == STANDING
    session.step(0.5, upright, still)
    assert session.phase == BUCKLE1
    session.reset()
    assert session.phase == STANDING and session.source == 'pid'


def test_the_phase_decided_on_a_sample_applies_from_the_next_sample() -> None:
    cfg = load_config({})
    session = SessionController(cfg, SupervisorConfig(sit_down=cfg.groups['sit_down']),
                                [ScriptedRequest(1.0, REQUEST_STAND_UP)])
    seated = {'knee_left': math.radians(90.0), 'knee_right': math.radians(90.0)}
    still = {'knee_left': 0.0, 'knee_right': 0.0}
    session.step(0.99, seated, still)
    session.step(1.0, seated, still)             # the request is applied on this sample ...
    assert session.phase == STANDING_UP and session.source == 'idle'
    session.step(1.01, seated, still)            # ... and its controller runs from the next
    assert session.source == 'stand_up_ramp'


def test_a_stand_up_that_times_out_sits_the_patient_down_closed_loop() -> None:
    cfg = load_config({})
    session = SessionController(cfg, supervisor_config(cfg, stand_up_timeout_s=3.0),
                                [ScriptedRequest(0.1, REQUEST_STAND_UP)])
    stuck = {'knee_left': math.radians(50.0), 'knee_right': math.radians(50.0)}
    still = {'knee_left': 0.0, 'knee_right': 0.0}
    for i in range(320):
        pulse_width, _ = session.step(i * 0.01, stuck, still)
    assert session.phase == BUCKLE2 and session.source == 'onzoff'
    assert 'stand-up timeout' in session.supervisor.transitions[-2].reason
    # ONZOFF brakes a still knee half-way down (below its switching curve: OFF, hamstrings).
    assert pulse_width[0] < 320.0
