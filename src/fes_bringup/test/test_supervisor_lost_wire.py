"""
The supervisor SIGKILLed in each phase, judged by what the emulated device delivered.

One graph (fes_bringup.supervisor_loss_wire: emulated RehaStim 2 on a pty, the stimulator
driver with the installed channel map and limits, the real controller; a probe plays the
goniometer at 100 Hz of wall time and the operator) and supervisors in turn, each lost in a
phase of a different documented reaction and replaced at once:
- STANDING, stopped (SIGTERM: it leaves the graph at once, so the new one, which says SITTING,
  is alone at once), then SIGKILLed: held at the level before the loss, then ramped to zero,
  never above it;
- BUCKLE2, SIGKILLed: ramped to zero from the sit-down controller's level;
- SITTING, SIGKILLed: zero; a stand-up asked of the new supervisor while the dead one is still
  in the graph delivers nothing.
Between kills the run waits until DDS drops the dead supervisor (a contested phase is not
followed); here the supervisors announce a DDS participant lease of SUPERVISOR_LEASE_S instead of
Fast DDS's 20 s, so that wait is a few seconds and not most of the test's wall time; the one
killed in SITTING keeps the 20 s, since the check of a stand-up asked while it lingers needs its
ghost for the new supervisor's start and the watch (with 5 s, it had once gone). The alarms
(the controller's ERROR on /diagnostics, the stimulator's ``supervisor_alive`` false) must come
within ALARM_BOUND_S, a generous bound that only says they come from the liveliness lease and
not from DDS dropping the participant; the figures against 0.5 s are ``./fes bench
supervisor_loss_wire``'s. The unit tests below check ``judge`` on made-up deliveries.
"""

from typing import List

from fes_bringup.supervisor_loss_wire import EXCUSED, HOLD, judge, Loss, losses_in_each_phase
from fes_bringup.supervisor_loss_wire import RAMP, WireGraph, ZERO
from fes_control.controllers.phases import BUCKLE2, SITTING, STANDING

ALARM_BOUND_S = 1.5        # as test_supervisor_lost.py: the lease, not DDS's participant lease
# How long a killed supervisor lingers in the graph here (Fast DDS's 20 s in the stack and in
# ./fes bench supervisor_loss_wire): the reactions are the same, the waits for the ghost shorter.
SUPERVISOR_LEASE_S = 5


def test_the_wire_reaction_to_losing_the_supervisor(rclpy_context, ros_env, tmp_path) -> None:
    with WireGraph(rclpy_context, ros_env, tmp_path,
                   supervisor_lease_s=SUPERVISOR_LEASE_S) as graph:
        graph.start_supervisor()
        try:
            losses, problems, ghost = losses_in_each_phase(graph)
        except Exception:
            print(graph.logs()[-20000:])
            raise
        for note in graph.notes:
            print(note)
    print(f'longest wait for DDS to drop a killed supervisor: {ghost:.1f} s')
    assert [loss.phase for loss in losses] == [STANDING, STANDING, BUCKLE2, SITTING]
    assert not problems, problems
    for loss in losses:
        assert loss.controller_alarm_s < ALARM_BOUND_S, loss
        assert loss.stimulator_alarm_s < ALARM_BOUND_S, loss


# --- judge, on made-up deliveries (no ROS) --------------------------------------------------

LEVEL = [300.0, 0.0] * 4 + [100.0, 0.0] * 4


def deliveries(widths: List[float], start_s: float = 9.0, period_s: float = 0.01) -> list:
    """Return deliveries every ``period_s`` from ``start_s``: channel 1 at the given widths."""
    return [(start_s + k * period_s,
             [w, 0.0] * 4 + ([100.0, 0.0] * 4 if w > 0 else [0.0] * 8))
            for k, w in enumerate(widths)]


def loss(phase: int = STANDING, level=None) -> Loss:
    return Loss(phase, 'killed', 10.0, list(LEVEL if level is None else level), 0.25, 0.25)


def reaction(hold_s: float, ramp_s: float, end_s: float = 5.0) -> List[float]:
    """Channel 1 as documented: 300 until the alarm + hold, then a linear ramp to zero."""
    widths = []
    for k in range(int((10.0 + end_s - 9.0) / 0.01)):
        t = 9.0 + k * 0.01 - 10.25 - hold_s
        widths.append(300.0 if t <= 0 else max(0.0, 300.0 * (1.0 - t / ramp_s)))
    return [float(int(w)) for w in widths]


def test_judge_takes_the_documented_reactions() -> None:
    assert judge(loss(), deliveries(reaction(1.0, 1.0)), 1.0, 1.0, HOLD) == []
    assert judge(loss(BUCKLE2), deliveries(reaction(0.0, 1.0)), 1.0, 1.0, RAMP) == []
    zero = loss(SITTING, [0.0] * 16)
    assert judge(zero, deliveries([0.0] * 300), 1.0, 1.0, ZERO) == []


def test_judge_finds_a_raise_a_cut_a_late_or_missing_ramp() -> None:
    raised = reaction(1.0, 1.0)
    raised[110] = 310.0                                   # 0.1 s after the kill
    assert 'above the level before the kill' in judge(loss(), deliveries(raised), 1.0, 1.0,
                                                      HOLD)[0]
    cut = reaction(1.0, 1.0)
    cut[150] = 200.0                                      # within the hold
    assert 'within the hold' in judge(loss(), deliveries(cut), 1.0, 1.0, HOLD)[0]
    # Ramped at once instead of held: below the level within the hold.
    assert any('within the hold' in p for p in judge(loss(), deliveries(reaction(0.0, 1.0)),
                                                     1.0, 1.0, HOLD))
    # Ramped too slowly: above the line.
    assert any('above the ramp line' in p for p in judge(loss(), deliveries(reaction(1.0, 3.0)),
                                                         1.0, 1.0, HOLD))
    # Cut to zero at the end of the hold: no ramp.
    assert any('no ramp' in p for p in judge(loss(), deliveries(reaction(1.0, 0.01)), 1.0,
                                             1.0, HOLD))
    # Never ends.
    assert any('last delivery is not zero' in p for p in judge(
        loss(BUCKLE2), deliveries([300.0] * 600), 1.0, 1.0, RAMP))
    # Sitting: anything at all.
    lit = [0.0] * 300
    lit[200] = 20.0
    assert judge(loss(SITTING, [0.0] * 16), deliveries(lit), 1.0, 1.0, ZERO)
    assert judge(Loss(STANDING, 'killed', 10.0, LEVEL), deliveries(reaction(1.0, 1.0)), 1.0, 1.0,
                 HOLD) == ['no alarm of the controller']


def test_judge_excuses_a_dip_in_the_hold_only_when_the_device_io_lowered_the_output() -> None:
    dip = reaction(1.0, 1.0)
    dip[150] = 298.0
    assert judge(loss(), deliveries(dip), 1.0, 1.0, HOLD, io_limited=True)[0].startswith(
        EXCUSED)
    assert not judge(loss(), deliveries(dip), 1.0, 1.0, HOLD)[0].startswith(EXCUSED)
