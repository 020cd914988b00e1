"""Command authority without ROS: publisher watches, contested streams, the ceiling, latches."""

from fes_common.contract import ESTOP, FAULT, SITTING
from fes_common.testing import load_test_helper
from fes_stimulator.command_authority import (Authority, AuthorityConfig, CONTEST_DRAIN_S,
                                              Endpoint, fully_qualified, NAME_GRACE_S,
                                              UNKNOWN_NODE)
from fes_stimulator.envelope import EnvelopeState
from fes_stimulator.stimulator_core import CommandFilter, FilterConfig
import pytest

loopback_rig = load_test_helper(__file__, 'loopback_rig')

CONTROLLER = Endpoint('/controller', 'aa')
SUPERVISOR = Endpoint('/supervisor', 'bb')
STANDING = loopback_rig.STANDING


def authority(reaction: str = 'refuse', lockstep: bool = False) -> Authority:
    result = Authority(AuthorityConfig('/controller', '/supervisor', reaction, lockstep))
    result.commands.update(0.0, [CONTROLLER], 1)
    result.phases.update(0.0, [SUPERVISOR], 1)
    result.on_liveliness(1)
    return result


def test_names_resolve_in_the_namespace() -> None:
    assert fully_qualified('controller', '/') == '/controller'
    assert fully_qualified('controller', '/patient1') == '/patient1/controller'
    assert fully_qualified('/other/controller', '/patient1') == '/other/controller'


def test_a_sole_configured_publisher_is_not_an_alarm() -> None:
    auth = authority()
    assert auth.commands.sole() and not auth.contested() and auth.may_rise()
    assert auth.alarm() == ''


@pytest.mark.parametrize('others', [
    [Endpoint('/stray', 'cc')],                   # another node
    [Endpoint('/controller', 'cc')],              # a second process with the controller's name
])
def test_another_publisher_is_an_alarm_and_stops_rises(others) -> None:
    auth = authority()
    auth.commands.update(1.0, [CONTROLLER] + others, 2)
    assert auth.contested() and not auth.may_rise()
    assert 'stim/command' in auth.alarm()
    assert auth.latch_fault() == ''            # refuse: no fault
    assert authority('fault').latch_fault() == ''
    faulting = authority('fault')
    faulting.commands.update(1.0, [CONTROLLER] + others, 2)
    assert faulting.latch_fault().startswith('command authority')


def test_a_publisher_the_graph_does_not_show_is_contested() -> None:
    auth = authority()
    auth.commands.update(1.0, [CONTROLLER], 2)    # matched two, the graph shows one
    assert auth.contested()


def test_an_unknown_name_gets_a_grace_then_is_foreign() -> None:
    auth = authority()
    unknown = Endpoint(fully_qualified(UNKNOWN_NODE, '_NODE_NAMESPACE_UNKNOWN_'), 'cc')
    auth.commands.update(1.0, [CONTROLLER, unknown], 2)
    assert not auth.commands.foreign() and auth.alarm() == ''
    assert auth.contested()                    # but nothing rises meanwhile
    auth.commands.update(1.0 + NAME_GRACE_S, [CONTROLLER, unknown], 2)
    assert auth.commands.foreign() == [unknown]
    assert 'stim/command' in auth.alarm()


def test_contested_phases_follow_only_estop_and_fault() -> None:
    auth = authority()
    auth.phases.update(1.0, [SUPERVISOR, Endpoint('/stray', 'cc')], 2)
    assert auth.phase_allowed(ESTOP, (ESTOP, FAULT))
    assert auth.phase_allowed(FAULT, (ESTOP, FAULT))
    assert not auth.phase_allowed(STANDING, (ESTOP, FAULT))


def test_a_lost_supervisor_stops_rises_live_and_is_reported_in_lockstep() -> None:
    live, lockstep = authority(), authority(lockstep=True)
    for auth in (live, lockstep):
        auth.on_liveliness(0)
        assert 'supervisor liveliness lost' in auth.alarm()
        assert auth.liveliness_lapses == 1
    assert not live.may_rise()
    assert lockstep.may_rise()
    never_seen = Authority(AuthorityConfig('/controller', '/supervisor', lockstep=True))
    assert not never_seen.may_rise()           # never seen alive: no rise in either mode


@pytest.mark.parametrize('lockstep', [False, True])
def test_a_phase_from_the_sole_supervisor_stands_for_its_liveliness_only_in_lockstep(
        lockstep: bool) -> None:
    auth = Authority(AuthorityConfig('/controller', '/supervisor', lockstep=lockstep))
    auth.commands.update(0.0, [CONTROLLER], 1)
    auth.phases.update(0.0, [SUPERVISOR, Endpoint('/stray', 'cc')], 2)
    auth.on_supervisor_phase()                 # contested: not the supervisor's word alone
    assert not auth.supervisor_seen_alive
    auth.phases.update(CONTEST_DRAIN_S + 1.0, [SUPERVISOR], 1)
    auth.on_supervisor_phase()                 # no liveliness event has come
    assert auth.supervisor_seen_alive == lockstep
    assert auth.may_rise() == lockstep         # live, only DDS's liveliness lets it rise


def test_a_forged_high_sequence_does_not_lock_the_stream_out() -> None:
    command_filter = CommandFilter(FilterConfig(max_sequence_step=100))
    command_filter.phase = STANDING
    assert command_filter.check(0.00, 0.00, 'pid', STANDING, 1) == ''
    assert command_filter.check(0.01, 0.01, 'pid', STANDING, 2 ** 31 - 5).startswith('sequence')
    # The genuine stream goes on at once, every command accepted.
    for k in range(2, 200):
        assert command_filter.check(0.01 * k, 0.01 * k, 'pid', STANDING, k) == ''


def test_commands_lost_in_a_stall_are_not_a_jump() -> None:
    command_filter = CommandFilter(FilterConfig(max_sequence_step=100, max_sequence_rate_hz=1000))
    command_filter.phase = STANDING
    assert command_filter.check(0.0, 0.0, 'pid', STANDING, 1) == ''
    # 0.9 s stalled at 100 Hz: 90 commands lost, then the stream goes on.
    assert command_filter.check(0.9, 0.9, 'pid', STANDING, 92, only_continuation=True) == ''
    # 2 s lost (longer than a source's restart time): still the same stream, contested or not.
    assert command_filter.check(2.9, 2.9, 'pid', STANDING, 292, only_continuation=True) == ''


def test_a_topic_stays_contested_while_a_departed_publisher_s_commands_may_be_queued() -> None:
    auth = authority()
    auth.commands.update(1.0, [CONTROLLER, Endpoint('/stray', 'cc')], 2)
    auth.commands.update(1.2, [CONTROLLER], 1)          # the stray left the graph
    assert auth.commands.sole() and auth.alarm() == ''  # no alarm: nobody else is there
    assert auth.contested() and not auth.may_rise()     # but only the continuation passes
    auth.commands.update(1.0 + CONTEST_DRAIN_S, [CONTROLLER], 1)
    assert not auth.contested() and auth.may_rise()
    # A publisher the graph showed only as a matched count drains the same way.
    auth.commands.update(5.0, [CONTROLLER], 2)
    auth.commands.update(5.1, [CONTROLLER], 1)
    assert auth.contested()
    auth.commands.update(5.0 + CONTEST_DRAIN_S, [CONTROLLER], 1)
    assert not auth.contested()


def test_contested_only_the_continuation_of_the_stream_passes() -> None:
    command_filter = CommandFilter(FilterConfig())
    command_filter.phase = STANDING
    assert command_filter.check(0.0, 0.0, 'pid', STANDING, 10) == ''
    assert command_filter.check(0.01, 0.01, 'spoof', STANDING, 1, only_continuation=True)
    assert command_filter.check(0.01, 0.01, 'pid', STANDING, 9000, only_continuation=True)
    assert command_filter.check(0.01, 0.01, 'pid', STANDING, 11, only_continuation=True) == ''


def rig_with(auth: Authority) -> 'loopback_rig.Rig':
    rig = loopback_rig.Rig('sciencemode2')
    rig.core.authority = auth
    rig.start()
    return rig


def test_no_rise_while_contested_and_the_genuine_stream_still_lowers() -> None:
    auth = authority()
    rig = rig_with(auth)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    before = list(rig.delivered())
    auth.commands.update(rig.t, [CONTROLLER, Endpoint('/stray', 'cc')], 2)
    rig.advance(0.3, [300.0] * 8, [80.0] * 8)      # the genuine stream asks for more
    assert rig.delivered() == before                # held at the ceiling, no cut
    rig.advance(0.3, [100.0] * 8, [50.0] * 8)      # and for less: followed
    assert rig.delivered()[0] == 100.0
    rig.advance(0.3, [300.0] * 8, [80.0] * 8)      # the ceiling fell with it
    assert rig.delivered()[0] == 100.0
    auth.commands.update(rig.t, [CONTROLLER], 1)   # the stray is gone
    rig.advance(CONTEST_DRAIN_S / 2, [300.0] * 8, [80.0] * 8)
    assert rig.delivered()[0] == 100.0              # its commands may still be queued
    auth.commands.update(rig.t + CONTEST_DRAIN_S, [CONTROLLER], 1)   # drained: rises again
    rig.advance(0.3, [300.0] * 8, [80.0] * 8)
    assert rig.delivered()[0] == 300.0


def test_the_fault_reaction_latches_until_rearm() -> None:
    auth = authority('fault')
    rig = rig_with(auth)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    auth.commands.update(rig.t, [CONTROLLER, Endpoint('/stray', 'cc')], 2)
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    assert rig.core.envelope.state == EnvelopeState.FAULT
    auth.commands.update(rig.t, [CONTROLLER], 1)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert rig.core.envelope.state == EnvelopeState.FAULT and max(rig.delivered()) == 0.0
    assert rig.core.rearm(rig.t)[0]
    auth.commands.update(rig.t + CONTEST_DRAIN_S, [CONTROLLER], 1)
    rig.advance(0.5, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0


def test_no_output_until_the_supervisor_is_seen_alive() -> None:
    auth = Authority(AuthorityConfig('/controller', '/supervisor'))
    auth.commands.update(0.0, [CONTROLLER], 1)
    auth.phases.update(0.0, [SUPERVISOR], 1)
    rig = rig_with(auth)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert max(rig.delivered()) == 0.0
    auth.on_liveliness(1)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0
    auth.on_liveliness(0)                           # lost while stimulating: held, not cut
    rig.advance(0.3, [300.0] * 8, [80.0] * 8)
    assert rig.delivered()[0] == 200.0


@pytest.mark.parametrize('latch', ['estop', 'fault'])
def test_deactivate_activate_keeps_the_latch_until_rearm(latch: str) -> None:
    rig = rig_with(authority())
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    if latch == 'estop':
        rig.core.emergency_stop(rig.t)
    else:
        rig.core.envelope.fault('test fault')
    rig.core.deactivate(rig.t)
    rig.advance(0.2)
    assert rig.core.activate(rig.t)[0]
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert max(rig.delivered()) == 0.0
    assert rig.core.envelope.state in (EnvelopeState.ESTOP, EnvelopeState.FAULT)
    assert rig.core.rearm(rig.t)[0]
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0


def labelled(rig: 'loopback_rig.Rig', phase: int, width: float) -> str:
    """Send one command labelled ``phase`` at ``width`` on every channel."""
    rig.sequence += 1
    return rig.core.command(rig.t, rig.t, 'test', phase, rig.sequence, [width] * 8, [50.0] * 8)


def advance_labelled(rig: 'loopback_rig.Rig', seconds: float, phase: int, width: float) -> None:
    end = rig.t + seconds
    while rig.t < end - 1e-12:
        rig.step()
        labelled(rig, phase, width)


def test_a_restarted_supervisor_saying_sitting_does_not_cut_the_held_pattern() -> None:
    # The supervisor is lost while standing and a new one, which says SITTING, is alone and
    # alive at once (it was stopped, not crashed: no endpoints left behind). The controller holds
    # the standing pattern, labelled STANDING, then ramps it to zero: that must reach the
    # device, not the stimulator's own silence reaction to refused commands.
    auth = authority()
    rig = rig_with(auth)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    auth.on_liveliness(0)                           # the old supervisor is gone
    advance_labelled(rig, 0.2, STANDING, 200.0)
    auth.on_liveliness(1)                           # the new one: alive, alone
    assert rig.core.set_phase(rig.t, SITTING)
    held = []
    for _ in range(150):                            # 1.5 s of the controller's hold
        rig.step()
        held.append((labelled(rig, STANDING, 200.0), rig.delivered()[0]))
    # Neither refused, nor cut or ramped down by the stimulator's silence reaction.
    assert all(r == '' and w == 200.0 for r, w in held[20:]), held[20:30]
    assert rig.core.deferred_phase == SITTING and rig.core.phases_deferred == 1
    advance_labelled(rig, 0.3, STANDING, 300.0)     # no rise on the phase of a lost supervisor
    assert rig.delivered()[0] == 200.0
    for width in [150.0, 100.0, 50.0, 0.0, 0.0]:    # the controller's ramp, followed down
        advance_labelled(rig, 0.1, STANDING, width)
        assert rig.delivered()[0] == width
    assert rig.core.deferred_phase is None and rig.core.filter.phase == SITTING
    assert labelled(rig, SITTING, 0.0) == ''        # now the restarted supervisor's phase
    assert labelled(rig, STANDING, 200.0) != ''


def test_sitting_without_a_loss_or_with_the_output_zero_is_followed_at_once() -> None:
    auth = authority()
    rig = rig_with(auth)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert rig.core.set_phase(rig.t, SITTING)       # no loss: at once (SIT_DOWN -> SITTING)
    assert rig.core.filter.phase == SITTING and rig.core.deferred_phase is None
    rig.core.set_phase(rig.t, STANDING)
    advance_labelled(rig, 0.3, STANDING, 0.0)
    auth.on_liveliness(0)
    auth.on_liveliness(1)
    assert rig.core.set_phase(rig.t, SITTING)       # a loss, but the output is zero
    assert rig.core.filter.phase == SITTING and rig.core.deferred_phase is None
    # In lockstep a lapse is only reported: nothing deferred.
    auth = authority(lockstep=True)
    rig = rig_with(auth)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    auth.on_liveliness(0)
    auth.on_liveliness(1)
    assert rig.core.set_phase(rig.t, SITTING) and rig.core.filter.phase == SITTING


def test_a_contested_phase_alone_lets_the_sole_controller_change_its_source() -> None:
    # A supervisor restarted after a crash, beside the crashed one's endpoints: the controller's
    # reaction goes from fault_hold to fault_ramp_down (a new source). That ramp must reach the
    # device; only a contested stim/command restricts commands to the stream's continuation.
    auth = authority()
    rig = rig_with(auth)
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    auth.on_liveliness(0)
    auth.phases.update(rig.t, [SUPERVISOR, Endpoint('/supervisor', 'dd')], 2)
    for k, width in enumerate([200.0, 150.0, 100.0, 50.0, 0.0]):
        rig.step()
        assert rig.core.command(rig.t, rig.t, 'fault_ramp_down', STANDING, k + 1,
                                [width] * 8, [50.0] * 8) == '', width
        rig.advance(0.05)
        assert rig.delivered()[0] == width
    # The ceiling still holds: no rise.
    rig.step()
    rig.core.command(rig.t, rig.t, 'fault_ramp_down', STANDING, 10, [100.0] * 8, [50.0] * 8)
    rig.advance(0.05)
    assert rig.delivered()[0] == 0.0
    # A contested stim/command still takes only the continuation.
    auth.commands.update(rig.t, [CONTROLLER, Endpoint('/stray', 'cc')], 2)
    rig.step()
    assert 'continuation' in rig.core.command(rig.t, rig.t, 'other', STANDING, 1,
                                              [0.0] * 8, [50.0] * 8)
