"""How the controller follows the supervisor: lockstep order, and the reaction to its loss."""

import math

from fes_control.controllers.factory import load_config
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, ESTOP, FAULT, SIT_DOWN, SITTING
from fes_control.controllers.phases import STANDING, STANDING_UP
from fes_control.controllers.switch import PhaseSwitch
from fes_control.supervisor.follower import PhaseFollower
import numpy as np
import pytest

HOLD_S = 2.0
RAMP_S = 1.0
MS = 1_000_000


def follower(lockstep: bool = True, phase: int = SITTING, previous: int = SITTING,
             alive: bool = True) -> PhaseFollower:
    result = PhaseFollower(lockstep, HOLD_S, RAMP_S)
    result.on_phase(phase, previous)
    if alive:
        result.on_liveliness(0.0, True)
    return result


def test_lockstep_runs_a_sample_in_the_phase_decided_on_the_sample_before() -> None:
    f = follower()
    assert f.ready() and f.for_sample(10 * MS, 0.01) == (SITTING, SITTING)
    assert not f.ready()                          # sample 20 ms waits for the answer to 10 ms
    f.on_verdict(10 * MS, STANDING_UP, SITTING)   # decided on the 10 ms sample
    assert f.ready()
    assert f.for_sample(20 * MS, 0.02) == (STANDING_UP, SITTING)
    # An answer for a later sample than the one run does not apply to this one yet.
    f.on_verdict(20 * MS, STANDING, STANDING_UP)
    f.on_verdict(30 * MS, BUCKLE1, STANDING)
    assert f.for_sample(30 * MS, 0.03) == (STANDING, STANDING_UP)
    assert f.for_sample(40 * MS, 0.04) == (BUCKLE1, STANDING)


def test_lockstep_ignores_phase_messages_once_answers_come_and_real_time_follows_them() -> None:
    lockstep = follower()
    lockstep.on_verdict(10 * MS, SITTING, SITTING)
    lockstep.on_phase(STANDING_UP, SITTING)        # reaches the controller before the answer
    assert lockstep.for_sample(20 * MS, 0.02) == (SITTING, SITTING)
    live = follower(lockstep=False)
    assert live.ready() and live.ready()           # nothing waits in real time
    live.on_verdict(10 * MS, SITTING, SITTING)
    live.on_phase(STANDING_UP, SITTING)
    assert live.for_sample(20 * MS, 0.02) == (STANDING_UP, SITTING)


def test_a_supervisor_that_missed_a_sample_does_not_block_the_next() -> None:
    f = follower()
    f.for_sample(10 * MS, 0.01)
    f.on_verdict(20 * MS, STANDING_UP, SITTING)   # it never saw the 10 ms sample
    assert f.ready()
    assert f.for_sample(20 * MS, 0.02) == (SITTING, SITTING)
    assert f.for_sample(30 * MS, 0.03) == (STANDING_UP, SITTING)
    f.on_verdict(10 * MS, BUCKLE1, STANDING)       # out of order: counted, not applied
    assert f.counters['verdicts_out_of_order'] == 1


def test_in_lockstep_a_lapse_alone_is_no_loss_but_an_unanswered_sample_is() -> None:
    f = follower(phase=STANDING, previous=STANDING_UP)
    f.for_sample(10 * MS, 0.01)
    assert not f.ready()
    f.on_liveliness(0.3, False)                 # a loaded machine ran its timer late
    assert f.loss is None and not f.ready() and f.counters['liveliness_lapses'] == 1
    f.on_liveliness(0.4, True)
    f.on_verdict(10 * MS, STANDING, STANDING_UP)
    assert f.ready() and f.for_sample(20 * MS, 0.02) == (STANDING, STANDING_UP)
    # Alive but silent: the sample runs in the phase known, no loss.
    assert not f.unanswered(0.6) and f.loss is None
    f.for_sample(30 * MS, 0.03)
    # Lapsed and silent: lost; nothing waits any more.
    f.on_liveliness(1.0, False)
    assert f.unanswered(1.2) and f.ready()
    assert f.for_sample(40 * MS, 1.2) == (FAULT, STANDING)
    assert f.counters['unanswered_samples'] == 2 and f.counters['supervisor_losses'] == 1


def test_in_real_time_a_lapse_is_a_loss_at_once() -> None:
    f = follower(lockstep=False, phase=STANDING, previous=STANDING_UP)
    f.on_liveliness(0.3, False)
    assert f.loss is not None and f.effective(0.3) == (FAULT, STANDING)


# The reaction to a lost supervisor in every phase: the controller the phase switch then runs.
@pytest.mark.parametrize('phase, previous, source', [
    (SITTING, SITTING, 'idle'),
    (STANDING_UP, SITTING, 'fault_hold'),
    (STANDING, STANDING_UP, 'fault_hold'),
    (BUCKLE1, STANDING, 'fault_ramp_down'),
    (BUCKLE2, BUCKLE1, 'fault_ramp_down'),
    (SIT_DOWN, BUCKLE2, 'fault_ramp_down'),
    (FAULT, STANDING, 'fault_hold'),          # it was holding the standing pattern: go on
    (FAULT, BUCKLE2, 'fault_ramp_down'),      # it was ramping down: go on
    (FAULT, FAULT, 'fault_ramp_down'),
    (FAULT, SITTING, 'idle'),
    (ESTOP, STANDING, 'idle'),
])
def test_losing_the_supervisor_runs_the_fallback_of_its_phase(
        phase: int, previous: int, source: str) -> None:
    f = follower(lockstep=False, phase=phase, previous=previous)
    switch = PhaseSwitch(load_config({}))
    f.on_liveliness(1.0, False)
    assert f.loss is not None and f.counters['supervisor_losses'] == 1
    switch.set_phase(*f.effective(1.0))
    assert switch.active.name == source
    assert f.phase == phase                   # the commands keep naming the supervisor's phase


def standing_levels(switch: PhaseSwitch) -> np.ndarray:
    """Stand the switch up to the end of its ramp and return the standing output."""
    still = {'knee_left': 0.0, 'knee_right': 0.0}
    switch.set_phase(STANDING_UP, SITTING)
    switch.step(0.0, still, still)
    switch.step(5.0, still, still)
    switch.set_phase(STANDING, STANDING_UP)
    upright = {'knee_left': math.radians(5.0), 'knee_right': math.radians(5.0)}
    return switch.step(5.01, upright, still)[0]


def run(f: PhaseFollower, switch: PhaseSwitch, t_s: float) -> np.ndarray:
    switch.set_phase(*f.effective(t_s))
    upright = {'knee_left': math.radians(5.0), 'knee_right': math.radians(5.0)}
    still = {'knee_left': 0.0, 'knee_right': 0.0}
    return switch.step(t_s, upright, still)[0]


def test_standing_without_a_supervisor_holds_then_ramps_down_and_a_restart_waits() -> None:
    switch = PhaseSwitch(load_config({'fallback_ramp_down_s': RAMP_S}))
    standing = standing_levels(switch)
    assert standing[0] > 0.0
    f = follower(lockstep=False, phase=STANDING, previous=STANDING_UP)
    f.on_liveliness(10.0, False)
    assert list(run(f, switch, 10.0)) == list(standing)
    assert list(run(f, switch, 11.99)) == list(standing)       # held for HOLD_S
    # A restarted supervisor says SITTING: it does not know the patient stands.
    f.on_liveliness(11.0, True)
    f.on_phase(SITTING, SITTING)
    assert f.counters['supervisor_returns'] == 1
    assert list(run(f, switch, 11.995)) == list(standing)
    ramp = [run(f, switch, 12.0 + 0.1 * i)[0] for i in range(10)]
    assert ramp[0] == standing[0] and 0.0 < ramp[-1] < 0.2 * standing[0]
    assert all(b < a for a, b in zip(ramp, ramp[1:]))          # a ramp, not a cut
    assert switch.active.name == 'fault_ramp_down' and f.loss is not None
    assert not run(f, switch, 13.0).any()                      # the ramp is over: follow it
    assert f.loss is None and switch.active.name == 'idle'


def test_a_stalled_supervisor_that_resumes_standing_is_followed_again() -> None:
    switch = PhaseSwitch(load_config({}))
    standing_levels(switch)
    f = follower(lockstep=False, phase=STANDING, previous=STANDING_UP)
    f.on_liveliness(10.0, False)
    run(f, switch, 10.1)
    assert switch.active.name == 'fault_hold'
    f.on_liveliness(10.4, True)                                # same supervisor, ...
    run(f, switch, 10.45)
    assert f.loss is not None                                  # ... not heard from yet
    f.on_verdict(10_450 * MS, STANDING, STANDING_UP)           # its answer: still standing
    run(f, switch, 10.5)
    assert f.loss is None and switch.active.name == 'pid'


def test_a_ramp_down_gives_way_to_a_resumed_supervisor_but_not_to_a_restarted_one() -> None:
    resumed = follower(lockstep=False, phase=BUCKLE2, previous=BUCKLE1)
    resumed.on_liveliness(1.0, False)
    assert resumed.effective(1.0) == (FAULT, FAULT)
    resumed.on_liveliness(1.2, True)             # the same supervisor, still sitting down
    resumed.on_verdict(1_200 * MS, BUCKLE2, BUCKLE1)
    assert resumed.effective(1.25) == (BUCKLE2, BUCKLE1) and resumed.loss is None
    f = follower(lockstep=False, phase=BUCKLE2, previous=BUCKLE1)
    f.on_liveliness(1.0, False)
    assert f.effective(1.0) == (FAULT, FAULT)
    f.on_liveliness(1.2, True)
    f.on_phase(SITTING, SITTING)                 # a new supervisor: the ramp runs to its end
    assert f.effective(1.5) == (FAULT, FAULT) and f.loss is not None
    assert f.effective(2.0) == (SITTING, SITTING) and f.loss is None
    g = follower(lockstep=False, phase=BUCKLE2, previous=BUCKLE1)
    g.on_liveliness(1.0, False)
    g.effective(1.0)
    g.on_liveliness(1.1, True)
    g.on_phase(ESTOP, BUCKLE2)                                 # e-stop: zero at once
    assert g.effective(1.2) == (ESTOP, BUCKLE2)


def test_a_supervisor_never_seen_is_not_lost() -> None:
    f = follower(lockstep=False, alive=False)
    f.on_liveliness(1.0, False)
    assert f.loss is None and f.effective(1.0) == (SITTING, SITTING)
    g = follower(alive=False)
    g.for_sample(10 * MS, 0.01)
    assert g.ready() and not g.unanswered(0.5)   # nothing to wait for, nothing lost


def test_with_two_phase_publishers_only_fault_and_estop_are_followed() -> None:
    live = follower(lockstep=False)
    live.on_phase(STANDING_UP, SITTING, sole=False)      # a stray publisher says stand up
    assert live.effective(0.1) == (SITTING, SITTING) and live.counters['phases_refused'] == 1
    live.on_phase(ESTOP, SITTING, sole=False)
    assert live.effective(0.2) == (ESTOP, SITTING)
    lockstep = follower()
    lockstep.for_sample(10 * MS, 0.01)
    lockstep.on_verdict(10 * MS, STANDING_UP, SITTING, sole=False)
    assert lockstep.ready()                              # answered, so lockstep goes on ...
    assert lockstep.for_sample(20 * MS, 0.02) == (SITTING, SITTING)   # ... in the old phase


def test_a_return_is_judged_on_a_phase_heard_after_it_not_on_the_last_one_before() -> None:
    """A restarted supervisor whose SITTING was refused must not bring back STANDING."""
    f = follower(lockstep=False, phase=STANDING, previous=STANDING_UP)
    f.on_liveliness(1.0, False)
    f.on_phase(SITTING, SITTING, sole=False)   # the new one, the dead one still in the graph
    f.on_liveliness(1.5, True)
    assert f.effective(1.6) == (FAULT, STANDING) and f.loss is not None
    f.on_verdict(1_600 * MS, SITTING, SITTING, sole=False)
    assert f.effective(1.7) == (FAULT, STANDING)
    f.on_verdict(1_700 * MS, SITTING, SITTING)  # the dead one has left the graph
    assert f.effective(1.8) == (FAULT, STANDING)  # SITTING: held until the ramp ends
    assert f.effective(1.0 + HOLD_S) == (FAULT, FAULT)
    assert f.effective(1.0 + HOLD_S + RAMP_S) == (SITTING, SITTING) and f.loss is None
    lockstep = follower(phase=STANDING, previous=STANDING_UP)
    lockstep.on_verdict(10 * MS, STANDING, STANDING_UP)
    lockstep.for_sample(20 * MS, 0.02)
    lockstep.on_liveliness(0.3, False)
    assert lockstep.unanswered(0.6)
    lockstep.on_liveliness(0.7, True)
    lockstep.on_verdict(20 * MS, SITTING, SITTING, sole=False)   # refused: no return
    assert lockstep.for_sample(30 * MS, 0.8) == (FAULT, STANDING)


def test_answers_of_the_lost_supervisor_taken_late_do_not_bring_back_its_phase() -> None:
    """Stopped while standing, its last answers queued: a restarted one must not be followed."""
    f = follower(lockstep=False, phase=STANDING, previous=STANDING_UP)
    f.on_verdict(990 * MS, STANDING, STANDING_UP)
    f.on_liveliness(1.0, False)                  # stopped (SIGTERM): it left the graph
    f.on_verdict(995 * MS, STANDING, STANDING_UP)   # its last answers, taken late
    f.on_phase(STANDING, STANDING_UP)
    f.on_liveliness(2.5, True)                   # a new supervisor
    assert f.effective(2.6) == (FAULT, STANDING) and f.loss is not None   # still held
    f.on_verdict(996 * MS, STANDING, STANDING_UP)   # and one taken after the new one is alive
    assert f.effective(2.7) == (FAULT, STANDING) and f.loss is not None
    f.on_verdict(2_600 * MS, SITTING, SITTING)   # the new one: SITTING, after the ramp
    assert f.effective(2.8) == (FAULT, STANDING)
    assert f.effective(1.0 + HOLD_S) == (FAULT, FAULT)
    assert f.effective(1.0 + HOLD_S + RAMP_S) == (SITTING, SITTING) and f.loss is None


def test_the_reaction_keeps_the_lost_supervisors_phase_as_its_label() -> None:
    """The commands' phase stays STANDING until the reaction ends, a restart heard or not."""
    f = follower(lockstep=False, phase=STANDING, previous=STANDING_UP)
    assert f.label() == STANDING
    f.on_liveliness(1.0, False)
    f.effective(1.0)
    f.on_liveliness(2.0, True)                   # a restarted supervisor
    f.on_verdict(2_000 * MS, SITTING, SITTING)
    assert f.effective(2.1) == (FAULT, STANDING) and f.label() == STANDING
    assert f.phase == SITTING                    # what the commands named before: refused
    assert f.effective(1.0 + HOLD_S) == (FAULT, FAULT) and f.label() == STANDING
    assert f.effective(1.0 + HOLD_S + RAMP_S) == (SITTING, SITTING) and f.label() == SITTING
