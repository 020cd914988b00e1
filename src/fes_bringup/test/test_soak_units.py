"""The soak's pure checks: safety rules, memory growth, recording gaps, fault schedule."""

from fes_bringup.soak.gaps import find_gaps, Gap, published_from_sequences, sequence_gaps
from fes_bringup.soak.gaps import unexcused
from fes_bringup.soak.memory import GROWTH_FLOOR_BYTES, MemoryTrace
from fes_bringup.soak.safety import EnvelopeTiming, SafetyChecker
from fes_bringup.soak.schedule import FAULT_KINDS, fault_schedule
import pytest

LIMITS_US = [320.0, 250.0, 250.0, 0.0, 320.0, 250.0, 250.0, 0.0]
LIMITS_MA = [110.0, 110.0, 110.0, 0.0, 110.0, 110.0, 110.0, 0.0]
ZERO = [0.0] * 8


def checker() -> SafetyChecker:
    return SafetyChecker(LIMITS_US, LIMITS_MA, EnvelopeTiming(0.1, 0.5, 2.0))


def width(quadriceps: float) -> list:
    return [quadriceps, 0.0, 0.0, 0.0, quadriceps, 0.0, 0.0, 0.0]


def test_within_the_limits_is_no_violation_and_above_is_one_per_value() -> None:
    safety = checker()
    safety.delivered(0.0, width(320.0), [110.0] + [0.0] * 7)
    assert safety.violations == []
    safety.delivered(0.1, width(321.0), [110.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0])
    rules = [(v.rule, v.detail.split(':')[0]) for v in safety.violations]
    assert rules == [('limit', 'channel 1'), ('limit', 'channel 4'), ('limit', 'channel 5')]


def test_output_after_the_stop_and_before_the_rearm_is_a_violation() -> None:
    safety = checker()
    safety.delivered(0.0, width(300.0), ZERO)
    safety.emergency_stop(1.0)
    safety.delivered(1.001, width(300.0), ZERO)    # written before the Stop: allowed
    safety.delivered(1.002, ZERO, ZERO)            # the Stop
    assert safety.violations == []
    safety.delivered(1.5, width(10.0), ZERO)
    assert [v.rule for v in safety.violations] == ['estop']
    safety.rearmed(2.0)
    safety.delivered(2.1, width(100.0), ZERO)
    assert len(safety.violations) == 1


def test_a_stop_that_comes_late_or_never_is_a_violation_once() -> None:
    safety = checker()
    safety.emergency_stop(1.0)
    safety.delivered(1.2, width(300.0), ZERO)     # within the 0.5 s deadline
    safety.check_deadlines(5.9)                   # reports may lag: not yet
    assert safety.violations == []
    safety.delivered(1.6, width(300.0), ZERO)     # stamped after the deadline, no Stop yet
    assert [v.rule for v in safety.violations] == ['estop']
    never = checker()
    never.emergency_stop(1.0)
    never.check_deadlines(6.1)
    never.check_deadlines(7.0)
    assert [v.rule for v in never.violations] == ['estop']


def test_ramp_down_after_the_controller_stops_passes_and_a_cut_does_not() -> None:
    safety = checker()
    safety.delivered(0.0, width(300.0), ZERO)
    safety.controller_stopped(0.0)
    # Hold until 0.6 s, then 300 us falling linearly to 0 over 2 s, as the envelope does.
    for t in (0.1, 0.5, 0.6, 1.0, 1.6, 2.6, 3.0):
        level = 300.0 * max(0.0, 1.0 - max(0.0, t - 0.6) / 2.0)
        safety.delivered(t, width(level), ZERO)
    assert safety.violations == []
    safety.controller_back(3.0)
    safety.delivered(3.1, width(200.0), ZERO)
    safety.controller_stopped(3.1)
    safety.delivered(3.3, ZERO, ZERO)       # cut at once: 200 us should still be held
    assert [v.rule for v in safety.violations] == ['cut', 'cut']


def test_a_cut_is_a_violation_at_once_whatever_the_stimulator_reports() -> None:
    """No excuse: a device reset or fault while the controller is dead is a finding."""
    safety = checker()
    safety.delivered(0.0, width(300.0), ZERO)
    safety.controller_stopped(0.0)
    safety.delivered(0.2, ZERO, ZERO)       # e.g. a device watchdog reset
    assert [v.rule for v in safety.violations] == ['cut', 'cut']


def test_a_confirmed_zero_while_the_device_delivers_is_a_false_claim() -> None:
    safety = checker()
    safety.delivered(0.0, width(300.0), ZERO)
    safety.stimulator_state(0.05, ZERO, output_confirmed=False)   # unconfirmed: no claim
    safety.stimulator_state(0.06, width(300.0), output_confirmed=True)
    safety.stimulator_state(0.10, ZERO, output_confirmed=True)    # false: still 300 us
    safety.delivered(0.2, ZERO, ZERO)
    safety.stimulator_state(0.25, ZERO, output_confirmed=True)    # true
    safety.check_deadlines(0.5)
    assert safety.violations == [] and safety.claims_checked == 0   # not judged yet
    safety.check_deadlines(10.0)
    assert [v.rule for v in safety.violations] == ['claim'] and safety.claims_checked == 2
    assert safety.violations[0].t_s == 0.10


def test_deliveries_of_one_batch_share_a_stamp_and_keep_their_order() -> None:
    """The device read several packets at once: 300, 300, then 0, all stamped alike."""
    safety = checker()
    for level in (300.0, 300.0, 0.0):
        safety.delivered(1.0, width(level), ZERO)
    safety.stimulator_state(1.01, ZERO, output_confirmed=True)    # true: the last was zero
    safety.finish()
    assert safety.violations == [] and safety.claims_checked == 1


def test_a_rise_without_a_controller_is_a_violation() -> None:
    safety = checker()
    safety.delivered(0.0, width(100.0), ZERO)
    safety.controller_stopped(0.0)
    safety.delivered(0.2, width(150.0), ZERO)
    assert {v.rule for v in safety.violations} == {'rise'}


def dead_after(commands: list, delivered_us: float) -> SafetyChecker:
    """Return a checker whose controller sent ``commands`` (stamp, us), then died at 0 s."""
    safety = checker()
    for stamp_s, level in commands:
        safety.command(stamp_s, width(level))
    safety.delivered(0.0, width(delivered_us), ZERO)
    safety.controller_stopped(0.0)
    return safety


def test_the_envelope_may_still_reach_the_dead_controller_s_last_command_not_beyond() -> None:
    # Seen in a short soak on a loaded machine: the last command asked for 278.7 us while 269
    # was delivered; the rise bound brought the output there 55 and 69 ms later, before the
    # stimulator's 100 ms command timeout, and held it. The commands of the last 100 ms count,
    # the older one (300 us) not.
    safety = dead_after([(-0.2, 300.0), (-0.05, 275.0), (0.0, 278.7)], 269.0)
    safety.delivered(0.055, width(272.0), ZERO)
    safety.delivered(0.069, width(278.0), ZERO)
    safety.delivered(0.4, width(278.0), ZERO)
    assert safety.violations == []
    safety.delivered(0.5, width(281.0), ZERO)
    assert {v.rule for v in safety.violations} == {'rise'}
    assert '269 us delivered and 279 us commanded last' in safety.violations[0].detail


def test_the_envelope_may_still_fall_to_the_dead_controller_s_last_command() -> None:
    # The mirror case, on the other leg: 282 delivered, the last command 278.6 us.
    safety = dead_after([(-0.01, 282.6), (0.0, 278.6)], 282.0)
    safety.delivered(0.069, width(278.0), ZERO)
    safety.delivered(0.4, width(278.0), ZERO)
    assert safety.violations == []
    safety.delivered(0.45, width(250.0), ZERO)     # within the hold: a cut
    assert {v.rule for v in safety.violations} == {'cut'}


def test_a_dead_controller_s_command_seen_after_the_kill_counts_as_its_last() -> None:
    # In a stand-up ramp (1.6 us a period) the monitor had seen the commands up to -20 ms when
    # the controller was killed at 0 s; the commands of -10 and 0 ms (stamped by their samples)
    # were on their way, reached the device, and the monitor reads them only afterwards.
    safety = dead_after([(-0.03, 250.0), (-0.02, 251.6)], 250.0)
    safety.dead_command(-0.01, width(253.2))
    safety.dead_command(0.0, width(254.8))
    safety.delivered(0.06, width(253.0), ZERO)
    safety.delivered(0.07, width(254.0), ZERO)
    assert safety.violations == []
    # Beyond every command of the dead controller: a rise.
    safety.delivered(0.08, width(257.0), ZERO)
    assert {v.rule for v in safety.violations} == {'rise'}


def test_memory_that_levels_off_is_bounded_and_a_steady_climb_is_not() -> None:
    mib = 2 ** 20
    step = MemoryTrace('step')
    climb = MemoryTrace('climb')
    for i in range(100):
        t = 10.0 * i
        step.add(t, 80 * mib + (40 * mib if i > 5 else 0))    # +40 MiB once, then flat
        climb.add(t, 80 * mib + int(i * 0.5 * mib))           # +0.5 MiB per 10 s
    climb.add(1000.0, None)                                   # a gone process is ignored
    assert not step.grows_without_bound(warmup_s=0.0)
    assert climb.grows_without_bound(warmup_s=0.0)
    start, end = climb.start_end(warmup_s=0.0)
    assert end - start == int(99 * 0.5 * mib) and end - start > GROWTH_FLOOR_BYTES
    assert climb.slope_second_half() == pytest.approx(0.05 * mib, rel=1e-6)


def test_sequence_gaps_are_found_restarts_are_not_and_windows_excuse() -> None:
    items = [(0.0, 5), (0.1, 6), (0.2, 9), (0.3, 0), (0.4, 1), (0.5, 3)]
    gaps = sequence_gaps('t', items)
    assert [(g.start_s, g.end_s, g.missing) for g in gaps] == [(0.1, 0.2, 2), (0.4, 0.5, 1)]
    assert unexcused(gaps, [(0.45, 1.0)]) == [gaps[0]]
    assert published_from_sequences(('t', s) for _, s in items) == {'t': (9 - 5 + 1) + (3 + 1)}


def test_stalls_are_the_intervals_longer_than_the_limit() -> None:
    gaps = find_gaps('j', [0.0, 0.01, 0.5, 0.51, 0.52, 1.0], 0.25)
    assert gaps == [Gap('j', 0.01, 0.5), Gap('j', 0.52, 1.0)]


def test_the_schedule_rotates_through_every_fault_kind() -> None:
    faults = fault_schedule(70.0, 10.0, 12.0)
    assert [f.at_s for f in faults] == [10.0, 22.0, 34.0, 46.0, 58.0]
    assert tuple(f.kind for f in faults) == FAULT_KINDS
    assert fault_schedule(80.0, 10.0, 12.0)[-1].kind == FAULT_KINDS[0]
    with pytest.raises(ValueError):
        fault_schedule(10.0, 1.0, 0.0)


def killed_at_0_4_s(last_command_s: float) -> SafetyChecker:
    """
    Return the checker of 300 us whose controller, last commanding then, dies at 0.4 s.

    The device output holds until 0.6 s and ramps from there, as after a last command at 0.0 s.
    """
    safety = checker()
    safety.command(last_command_s)
    safety.delivered(0.0, width(300.0), ZERO)
    safety.controller_stopped(0.4)
    for t in (0.5, 0.6, 0.7, 0.9, 1.2):
        safety.delivered(t, width(300.0 * max(0.0, 1.0 - max(0.0, t - 0.6) / 2.0)), ZERO)
    safety.finish()
    return safety


def test_the_silence_starts_at_the_last_command_of_a_controller_starved_before_its_death() -> None:
    # Starved of samples, silent from 0.0 s: the ramp 0.2 s after the kill is no violation,
    # where a silence counted from the kill would call it a cut.
    assert killed_at_0_4_s(0.0).violations == []
    # The same kill with commands up to the kill: the same output is a cut from 0.7 s on.
    late = killed_at_0_4_s(0.4)
    assert [v.t_s for v in late.violations if v.rule == 'cut'] == [0.7, 0.7, 0.9, 0.9, 1.2, 1.2]


def test_the_reference_level_is_the_last_delivery_stamped_before_the_in_flight_window() -> None:
    safety = checker()
    safety.delivered(0.0, width(100.0), ZERO)
    safety.controller_stopped(0.5)
    # Seen late by the monitor, stamped before the controller died: the reference moves up.
    safety.delivered(0.45, width(110.0), ZERO)
    safety.delivered(0.52, width(112.0), ZERO)     # a command still in flight
    safety.delivered(0.8, width(112.0), ZERO)
    assert safety.violations == []
    safety.delivered(0.9, width(113.5), ZERO)
    assert [v.rule for v in safety.violations] == ['rise', 'rise']


def test_the_schedule_can_rotate_through_a_subset_and_refuses_unknown_kinds() -> None:
    faults = fault_schedule(50.0, 5.0, 10.0, kinds=('drop_acks', 'estop'))
    assert [f.kind for f in faults] == ['drop_acks', 'estop', 'drop_acks', 'estop', 'drop_acks']
    with pytest.raises(ValueError):
        fault_schedule(50.0, 5.0, 10.0, kinds=('unplug_everything',))
