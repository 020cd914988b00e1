"""The supervisor state machine: requests, knee thresholds, e-stop and the fault table."""

import math

from fes_control.controllers.factory import load_config, SCALAR_SPECS
from fes_control.controllers.params import ControllerConfigError
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, ESTOP, FAULT, SIT_DOWN, SITTING
from fes_control.controllers.phases import STANDING, STANDING_UP
from fes_control.supervisor.state_machine import ACTION_CALIBRATE, ACTION_ESTOP
from fes_control.supervisor.state_machine import MAX_SCHEDULE_AHEAD_S, MAX_SCHEDULED_REQUESTS
from fes_control.supervisor.state_machine import REQUEST_RESET, REQUEST_SIT_DOWN
from fes_control.supervisor.state_machine import REQUEST_STAND_UP, Supervisor
from fes_control.supervisor.state_machine import supervisor_config, SUPERVISOR_SPECS
from fes_control.supervisor.state_machine import SupervisorConfig
import pytest


def knees(left_deg: float, right_deg: float) -> dict:
    return {'knee_left': math.radians(left_deg), 'knee_right': math.radians(right_deg)}


def make_supervisor(**changes: object) -> Supervisor:
    cfg = load_config({'sit_down.left.unlock_knee_deg': 10.0,
                       'sit_down.right.unlock_knee_deg': 8.0,
                       'sit_down.left.seat_knee_deg': 80.0, 'sit_down.right.seat_knee_deg': 85.0,
                       'sit_down.left.ramp_down_s': 0.5, 'sit_down.right.ramp_down_s': 0.3})
    supervisor = Supervisor(SupervisorConfig(sit_down=cfg.groups['sit_down'], **changes))
    supervisor.on_stimulator_state(0.0, None, False, True)
    return supervisor


def standing(supervisor: Supervisor, t: float = 1.0) -> Supervisor:
    supervisor.on_joint_sample(0.0, knees(90.0, 90.0))
    assert supervisor.request(0.0, REQUEST_STAND_UP)[0]
    supervisor.on_joint_sample(t, knees(3.0, 3.0))
    assert supervisor.phase == STANDING
    return supervisor


def test_stand_up_needs_a_valid_knee_sample() -> None:
    supervisor = make_supervisor()
    accepted, phase, message = supervisor.request(0.0, REQUEST_STAND_UP)
    assert not accepted and phase == SITTING and 'no knee sample' in message
    supervisor.on_joint_sample(0.0, knees(90.0, 90.0))
    assert supervisor.request(0.0, REQUEST_STAND_UP) == (
        True, STANDING_UP, 'standing up: open-loop ramp')


def test_standing_up_ends_when_both_knees_are_upright_and_calibrates() -> None:
    supervisor = make_supervisor(upright_knee_deg=10.0)
    supervisor.on_joint_sample(0.0, knees(90.0, 90.0))
    supervisor.request(0.0, REQUEST_STAND_UP)
    supervisor.on_joint_sample(1.0, knees(9.0, 11.0))
    assert supervisor.phase == STANDING_UP
    assert supervisor.drain_actions() == []
    supervisor.on_joint_sample(1.1, knees(9.0, 10.0))
    assert supervisor.phase == STANDING and supervisor.previous_phase == STANDING_UP
    supervisor.on_joint_sample(2.05, knees(5.0, 5.0))
    supervisor.tick(2.05)                        # 0.95 s into STANDING: not yet
    assert supervisor.drain_actions() == []
    supervisor.on_joint_sample(2.1, knees(5.0, 5.0))
    supervisor.tick(2.1)                         # calibration_delay_s = 1 s
    assert supervisor.drain_actions() == [ACTION_CALIBRATE]
    supervisor.on_joint_sample(2.2, knees(5.0, 5.0))
    supervisor.tick(2.2)
    assert supervisor.drain_actions() == []      # once per STANDING


def test_requests_outside_their_phases_are_refused() -> None:
    supervisor = make_supervisor()
    supervisor.on_joint_sample(0.0, knees(90.0, 90.0))
    assert supervisor.request(0.0, REQUEST_SIT_DOWN)[0] is False
    assert supervisor.request(0.0, REQUEST_RESET)[0] is False
    assert supervisor.request(0.0, 99)[0] is False
    standing(supervisor)
    assert supervisor.request(2.0, REQUEST_STAND_UP)[0] is False
    assert supervisor.phase == STANDING


def test_sit_down_stages_follow_each_leg_and_the_slower_one_sets_the_phase() -> None:
    supervisor = standing(make_supervisor())
    assert supervisor.request(2.0, REQUEST_SIT_DOWN) == (True, BUCKLE1, 'sitting down')
    supervisor.on_joint_sample(2.1, knees(9.0, 8.0))    # right unlocked (8), left not (10)
    assert supervisor.phase == BUCKLE1
    supervisor.on_joint_sample(2.2, knees(10.0, 9.0))
    assert supervisor.phase == BUCKLE2
    supervisor.on_joint_sample(2.3, knees(81.0, 84.0))  # left seated (80), right not (85)
    assert supervisor.phase == BUCKLE2
    supervisor.on_joint_sample(2.4, knees(82.0, 85.0))
    assert supervisor.phase == SIT_DOWN
    supervisor.on_joint_sample(2.89, knees(87.0, 87.0))
    supervisor.tick(2.89)                                # the longer ramp (0.5 s) is not over
    assert supervisor.phase == SIT_DOWN
    supervisor.on_joint_sample(2.9, knees(88.0, 88.0))
    supervisor.tick(2.9)
    assert supervisor.phase == SITTING
    phases = [item.phase for item in supervisor.transitions]
    assert phases == [STANDING_UP, STANDING, BUCKLE1, BUCKLE2, SIT_DOWN, SITTING]


def test_estop_while_standing_latches_until_rearm_and_reset() -> None:
    supervisor = standing(make_supervisor())
    supervisor.drain_actions()
    supervisor.emergency_stop(2.0)
    assert supervisor.phase == ESTOP and supervisor.previous_phase == STANDING
    assert supervisor.drain_actions() == [ACTION_ESTOP]
    supervisor.on_stimulator_state(2.01, None, True, False)  # the stimulator latched it
    assert supervisor.request(3.0, REQUEST_SIT_DOWN)[0] is False
    assert supervisor.request(3.0, REQUEST_STAND_UP)[0] is False
    accepted, phase, message = supervisor.request(3.0, REQUEST_RESET)
    assert not accepted and phase == ESTOP and 're-arm' in message
    supervisor.on_stimulator_state(4.0, None, False, True)   # re-armed
    assert supervisor.request(4.0, REQUEST_RESET) == (True, SITTING, 'sitting')


def test_estop_reported_by_the_stimulator_enters_estop() -> None:
    supervisor = standing(make_supervisor())
    supervisor.on_stimulator_state(2.0, None, True, False)
    assert supervisor.phase == ESTOP


def test_stimulator_fault_enters_fault_and_needs_rearm() -> None:
    supervisor = standing(make_supervisor())
    supervisor.on_stimulator_state(2.0, 'missing acks', False, False)
    assert supervisor.phase == FAULT and 'missing acks' in supervisor.reason
    assert supervisor.stimulator_blocked
    assert not supervisor.holding_standing
    assert supervisor.request(2.5, REQUEST_RESET)[0] is False
    supervisor.on_stimulator_state(3.0, None, False, True)
    assert supervisor.request(5.0, REQUEST_RESET)[0] is True


def test_stale_knee_while_standing_holds_and_needs_a_sit_down_request() -> None:
    supervisor = standing(make_supervisor(sensor_timeout_s=0.1, fallback_ramp_down_s=1.5))
    supervisor.tick(1.09)
    assert supervisor.phase == STANDING
    supervisor.tick(1.11)
    assert supervisor.phase == FAULT and supervisor.previous_phase == STANDING
    assert supervisor.holding_standing and 'stale' in supervisor.reason
    assert supervisor.alarms
    assert supervisor.request(2.0, REQUEST_RESET)[0] is False   # would drop the patient
    accepted, phase, message = supervisor.request(2.0, REQUEST_SIT_DOWN)
    assert accepted and phase == FAULT and supervisor.previous_phase == FAULT
    assert 'open-loop' in message
    assert supervisor.request(3.4, REQUEST_RESET)[0] is False   # ramp-down not over
    assert supervisor.request(3.5, REQUEST_RESET) == (True, SITTING, 'sitting')


def test_sit_down_after_the_sensor_recovered_is_closed_loop() -> None:
    supervisor = standing(make_supervisor())
    supervisor.on_joint_sample(1.2, {'knee_left': float('nan'), 'knee_right': 0.05})
    assert supervisor.phase == FAULT and 'nan' in supervisor.reason
    supervisor.on_joint_sample(1.3, knees(4.0, 4.0))
    assert supervisor.phase == FAULT and supervisor.sensor_fault is None
    assert supervisor.request(1.4, REQUEST_SIT_DOWN) == (
        True, BUCKLE1, 'sitting down, closed loop (knee signals valid again)')


@pytest.mark.parametrize('phase_before', [BUCKLE1, BUCKLE2, SIT_DOWN])
def test_stale_knee_while_sitting_down_falls_back_to_the_ramp_down(phase_before: int) -> None:
    supervisor = standing(make_supervisor())
    supervisor.request(2.0, REQUEST_SIT_DOWN)
    angles = {BUCKLE1: (5.0, 5.0), BUCKLE2: (40.0, 40.0), SIT_DOWN: (86.0, 86.0)}[phase_before]
    supervisor.on_joint_sample(2.05, knees(*angles))
    assert supervisor.phase == phase_before
    supervisor.tick(2.2)
    assert supervisor.phase == FAULT and supervisor.previous_phase == phase_before
    assert not supervisor.holding_standing and 'ramp-down' in supervisor.reason


def test_out_of_range_knee_is_a_sensor_fault() -> None:
    supervisor = standing(make_supervisor(knee_max_deg=140.0))
    supervisor.on_joint_sample(1.2, knees(3.0, 150.0))
    assert supervisor.phase == FAULT and 'outside' in supervisor.reason


def test_health_flags_count_only_for_the_knee_signals() -> None:
    supervisor = standing(make_supervisor())
    supervisor.on_sensor_health(1.05, 'goniometer', ['ankle_left'])
    assert supervisor.phase == STANDING
    supervisor.on_sensor_health(1.06, 'goniometer', ['knee_right'])
    assert supervisor.phase == FAULT and 'knee_right' in supervisor.reason


def test_sensor_fault_while_sitting_refuses_stand_up_without_a_transition() -> None:
    supervisor = make_supervisor()
    supervisor.on_joint_sample(0.0, knees(90.0, 90.0))
    supervisor.on_sensor_health(0.1, 'goniometer', ['knee_left'])
    assert supervisor.phase == SITTING
    accepted, _, message = supervisor.request(0.2, REQUEST_STAND_UP)
    assert not accepted and 'knee_left' in message
    supervisor.on_sensor_health(0.3, 'goniometer', [])
    assert supervisor.request(0.4, REQUEST_STAND_UP)[0]


def test_a_supervisor_starts_only_sitting_or_standing() -> None:
    supervisor = make_supervisor()
    supervisor.reset(STANDING)
    assert supervisor.phase == STANDING and supervisor.transitions == []
    with pytest.raises(ValueError, match='BUCKLE2'):
        supervisor.reset(BUCKLE2)


def standing_up(supervisor: Supervisor, knee_deg: float = 90.0) -> Supervisor:
    supervisor.sample(0.0, knees(knee_deg, knee_deg))
    assert supervisor.request(0.0, REQUEST_STAND_UP)[0]
    return supervisor


def test_stand_up_that_does_not_straighten_the_knees_times_out_into_a_sit_down() -> None:
    supervisor = standing_up(make_supervisor(stand_up_timeout_s=4.0))
    for i in range(1, 400):                  # stuck half-way up, 45 deg, until 3.99 s
        supervisor.sample(i * 0.01, knees(45.0, 47.0))
    assert supervisor.phase == STANDING_UP and not supervisor.alarms
    supervisor.sample(4.0, knees(45.0, 47.0))
    assert supervisor.phase == BUCKLE1 and supervisor.previous_phase == STANDING_UP
    assert 'stand-up timeout' in supervisor.reason and 'left 45 deg' in supervisor.reason
    assert supervisor.alarms == [supervisor.reason]
    assert supervisor.counters['stand_up_timeouts'] == 1
    # The knees are already past their unlock angles: the controlled descent follows at once.
    supervisor.sample(4.01, knees(45.0, 47.0))
    assert supervisor.phase == BUCKLE2
    supervisor.sample(4.5, knees(86.0, 86.0))
    assert supervisor.phase == SIT_DOWN
    supervisor.sample(5.0, knees(88.0, 88.0))
    assert supervisor.phase == SITTING
    # A new attempt is allowed, with its own timeout.
    assert supervisor.request(5.1, REQUEST_STAND_UP)[0]
    supervisor.sample(6.0, knees(3.0, 3.0))
    assert supervisor.phase == STANDING and supervisor.counters['stand_up_timeouts'] == 1


def test_a_stand_up_that_ends_in_time_has_no_timeout() -> None:
    supervisor = standing_up(make_supervisor(stand_up_timeout_s=4.0))
    supervisor.sample(3.99, knees(9.0, 9.0))
    assert supervisor.phase == STANDING
    for i in range(400, 1000):
        supervisor.sample(i * 0.01, knees(4.0, 4.0))
    assert supervisor.phase == STANDING and not supervisor.alarms


@pytest.mark.parametrize('value', [float('nan'), float('inf'), float('-inf')])
@pytest.mark.parametrize('name', [spec.name for spec in SUPERVISOR_SPECS + SCALAR_SPECS])
def test_non_finite_supervisor_parameters_are_refused_by_name(name: str, value: float) -> None:
    with pytest.raises(ControllerConfigError) as error:
        make_supervisor(**{name: value})
    assert error.value.name == name and 'finite' in str(error.value)


def test_the_stand_up_timeout_must_leave_the_ramp_time_to_finish() -> None:
    cfg = load_config({'stand_up.left.ramp_time_s': 3.0})
    supervisor_config(cfg, stand_up_timeout_s=3.5)
    with pytest.raises(ControllerConfigError) as error:
        supervisor_config(cfg, stand_up_timeout_s=3.0)
    assert error.value.name == 'stand_up_timeout_s'


def test_a_scheduled_request_applies_at_its_sample_before_the_knee_transitions() -> None:
    supervisor = make_supervisor()
    supervisor.sample(0.99, knees(90.0, 90.0))
    ticket, refused = supervisor.schedule(0.99, 1.0, REQUEST_STAND_UP)
    assert refused is None and supervisor.phase == SITTING
    supervisor.watchdog(1.05)                      # between samples: not applied yet
    assert supervisor.phase == SITTING and ticket not in supervisor.outcomes
    supervisor.sample(1.0, knees(9.0, 9.0))        # stamped at its time: up, then upright
    assert supervisor.outcomes[ticket] == (True, STANDING_UP, 'standing up: open-loop ramp')
    assert [t.phase for t in supervisor.transitions] == [STANDING_UP, STANDING]
    assert all(t.t_s == 1.0 for t in supervisor.transitions)


def test_a_scheduled_request_without_samples_is_applied_by_the_watchdog() -> None:
    supervisor = standing(make_supervisor(sensor_timeout_s=0.1))
    ticket, _ = supervisor.schedule(1.0, 1.5, REQUEST_SIT_DOWN)
    supervisor.watchdog(1.55)
    assert ticket not in supervisor.outcomes
    supervisor.watchdog(1.61)                      # samples stale: FAULT, then the request
    assert supervisor.outcomes[ticket][0] and 'open-loop' in supervisor.outcomes[ticket][2]
    assert supervisor.phase == FAULT and supervisor.previous_phase == FAULT


def test_schedules_that_are_not_finite_too_far_ahead_or_too_many_are_refused() -> None:
    supervisor = make_supervisor()
    assert 'not finite' in supervisor.schedule(0.0, float('nan'), REQUEST_STAND_UP)[1]
    assert 'ahead' in supervisor.schedule(0.0, MAX_SCHEDULE_AHEAD_S + 1.0, REQUEST_STAND_UP)[1]
    for _ in range(MAX_SCHEDULED_REQUESTS):
        assert supervisor.schedule(0.0, 1.0, REQUEST_STAND_UP)[1] is None
    assert 'pending' in supervisor.schedule(0.0, 1.0, REQUEST_STAND_UP)[1]
    assert supervisor.counters['requests_refused'] == 3


def test_an_older_sample_is_ignored_and_a_flagged_one_is_a_fault() -> None:
    supervisor = standing(make_supervisor())
    supervisor.sample(0.5, knees(3.0, 3.0))        # older than the sample at 1.0 s
    assert supervisor.counters['samples_out_of_order'] == 1 and supervisor.phase == STANDING
    supervisor.sample(1.0, knees(3.0, 3.0))        # stamped alike (one serial read): taken
    assert supervisor.counters['samples'] == 1 and supervisor.counters['samples_out_of_order'] == 1
    supervisor.sample(1.1, knees(3.0, 3.0), problem='sample stamped 5 s ahead of the clock')
    assert supervisor.phase == FAULT and 'ahead of the clock' in supervisor.reason


def test_a_fault_cancels_scheduled_stand_ups_and_resets_but_not_a_sit_down() -> None:
    supervisor = standing(make_supervisor())
    stand_up, _ = supervisor.schedule(1.0, 5.0, REQUEST_STAND_UP)
    reset, _ = supervisor.schedule(1.0, 5.0, REQUEST_RESET)
    sit_down, _ = supervisor.schedule(1.0, 5.0, REQUEST_SIT_DOWN)
    supervisor.emergency_stop(1.5)
    assert supervisor.outcomes[stand_up] == (False, ESTOP, 'cancelled: the supervisor entered '
                                             'ESTOP')
    assert not supervisor.outcomes[reset][0] and sit_down not in supervisor.outcomes
    assert [item.ticket for item in supervisor.scheduled] == [sit_down]


def test_a_sit_down_while_sitting_cancels_the_scheduled_stand_ups_only() -> None:
    supervisor = make_supervisor()
    supervisor.sample(0.0, knees(90.0, 90.0))
    assert supervisor.request(0.1, REQUEST_SIT_DOWN)[0] is False      # nothing to cancel
    first, _ = supervisor.schedule(0.1, 5.0, REQUEST_STAND_UP)
    second, _ = supervisor.schedule(0.1, 6.0, REQUEST_STAND_UP)
    reset, _ = supervisor.schedule(0.1, 5.0, REQUEST_RESET)
    assert supervisor.request(0.2, REQUEST_SIT_DOWN) == (
        True, SITTING, 'staying seated: 2 scheduled STAND_UP cancelled')
    cancelled = (False, SITTING, 'cancelled: SIT_DOWN asked while sitting')
    assert supervisor.outcomes[first] == cancelled and supervisor.outcomes[second] == cancelled
    assert [item.ticket for item in supervisor.scheduled] == [reset]
    supervisor.sample(5.0, knees(90.0, 90.0))
    supervisor.sample(6.0, knees(90.0, 90.0))
    assert supervisor.phase == SITTING and supervisor.transitions == []
