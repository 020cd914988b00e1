"""
Device truth: what the stimulator reports is what the device confirmed; the rest is repaired.

The logic, with faults injected on the host's commands (before the emulated device reads them)
and on the device's answers. In-process, no ROS; the same scenarios run through the real nodes
over a pty in test_graph_device_truth.py.

At every step ``check_claims`` asserts that what stim/state would report as confirmed is never
below what the device delivers.
"""

import random

from fes_common.testing import load_test_helper
from fes_stimulator import sciencemode2 as sm2
from fes_stimulator.envelope import EnvelopeState
import pytest

loopback_rig = load_test_helper(__file__, 'loopback_rig')
Rig = loopback_rig.Rig
PROTOCOLS = loopback_rig.PROTOCOLS
WIDTH = [200.0] * 8
CURRENT = [50.0] * 8
ZERO = [0.0] * 8
ON = [min(200.0, w) for w in loopback_rig.WIDTH_LIMITS]


def stimulating(protocol: str) -> Rig:
    rig = loopback_rig.stimulating(protocol)
    assert rig.delivered() == ON
    return rig


def time_until(rig: Rig, predicate, limit_s: float, **advance) -> float:
    """Step until ``predicate()``; return the time it took (fails after ``limit_s``)."""
    start = rig.t
    while not predicate():
        assert rig.t - start < limit_s, f'not within {limit_s} s'
        rig.advance(loopback_rig.DT, check=rig.check_claims, **advance)
    return rig.t - start


@pytest.mark.parametrize('protocol', PROTOCOLS)
@pytest.mark.parametrize('fault', ['drop', 'corrupt'])
@pytest.mark.parametrize('commands', [True, False], ids=['commands', 'silence'])
def test_a_lost_first_stop_after_the_emergency_stop_is_sent_again(
        protocol: str, fault: str, commands: bool) -> None:
    rig = stimulating(protocol)
    faults = rig.device.faults
    faults.command_kind = 'stop'
    setattr(faults, f'{fault}_commands', 1)
    rig.core.emergency_stop(rig.t)
    assert rig.delivered() == ON          # the Stop never arrived (or arrived corrupted)
    rig.step(0.0)
    assert rig.core.delivered()[0] == ON          # no zero claimed: still on, and so reported
    # Dropped: unanswered, so unconfirmed. Corrupted: answered as not executed (SM2 -1, SM1 an
    # error ack), so the device is known to go on: confirmed, on.
    assert rig.core.output_confirmed() == (fault == 'corrupt')
    command = {'width': WIDTH, 'current': CURRENT} if commands else {}
    # Written again with the next command's answer, or by the repair every stop_retry_s.
    took = time_until(rig, lambda: rig.delivered() == ZERO, 0.15, **command)
    assert took <= rig.link.config.stop_retry_s + loopback_rig.DT
    rig.advance(0.1, check=rig.check_claims, **command)
    rig.step(0.0)                         # the answer to the last command's packet read
    assert rig.core.delivered()[0] == ZERO and rig.core.output_confirmed()
    assert rig.envelope.state == EnvelopeState.ESTOP and not rig.link.faulted
    assert getattr(rig.device, {'drop': 'commands_dropped',
                                'corrupt': 'commands_corrupted'}[fault]) == 1


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_a_stop_that_never_gets_through_latches_a_fault_and_is_never_claimed(
        protocol: str) -> None:
    rig = stimulating(protocol)
    rig.device.faults.command_kind = 'stop'
    rig.device.faults.drop_commands = 10 ** 6
    wire_before = len(rig.transport.wire)
    rig.core.emergency_stop(rig.t)
    rig.advance(1.0, check=rig.check_claims)
    io = rig.core.io
    assert io.faulted and 'Stop not confirmed by the device' in io.fault, io.fault
    assert rig.core.device_state() == 4 and not io.confirmed
    assert rig.link.counters.resends >= 5          # written again every stop_retry_s
    if protocol == 'sciencemode2':
        # No keep-alive while the Stop is unconfirmed: the device's own watchdog stops it.
        packets = sm2.PacketParser().feed(bytes(rig.transport.wire[wire_before:]))
        assert not any(p.command == sm2.WATCHDOG for p in packets)
        rig.advance(0.5, check=rig.check_claims)
        assert rig.device.watchdog_resets == 1 and rig.delivered() == ZERO
        # Its Init after the reset: stopped, but the Stops in flight are still lost, and an
        # Init may be a stale one: confirmed only by a Stop's answer, which never comes.
        rig.advance(1.0, check=rig.check_claims)
        assert rig.delivered() == ZERO and rig.core.io.fault
    else:
        # No watchdog on a RehaStim 1: it goes on, and stim/state says so (unconfirmed).
        assert rig.delivered() == ON and rig.core.delivered()[0] == ON


@pytest.mark.parametrize('protocol', PROTOCOLS)
@pytest.mark.parametrize('fault', ['drop', 'refuse'])
@pytest.mark.parametrize('target', [0.0, 100.0], ids=['zero', 'lower'])
def test_a_lost_or_refused_lowering_update_then_silence(protocol: str, fault: str,
                                                        target: float) -> None:
    """The device reaches the lower output soon, not after hold + ramp-down."""
    rig = stimulating(protocol)
    faults = rig.device.faults
    faults.command_kind = 'zero_update' if target == 0.0 else 'update'
    setattr(faults, f'{fault}_commands', 1)
    rig.command([target] * 8, CURRENT)                 # the controller's last command
    assert rig.delivered() == ON                       # lost or refused: still on
    lower = [min(target, w) for w in ON]
    took = time_until(rig, lambda: rig.delivered() == lower or rig.delivered() == ZERO, 0.5)
    assert took <= rig.link.config.ack_timeout_s + 2 * loopback_rig.DT
    rig.advance(0.05, check=rig.check_claims)
    assert rig.core.output_confirmed() and rig.core.delivered()[0] == rig.delivered()
    if fault == 'refuse' and protocol == 'sciencemode1':
        # A RehaStim 1 refusal is an error ack: a device fault, so the channel list stops.
        assert rig.envelope.state == EnvelopeState.FAULT and rig.delivered() == ZERO
    else:
        assert rig.delivered() == lower and rig.link.counters.resends >= 1


@pytest.mark.parametrize('protocol', PROTOCOLS)
@pytest.mark.parametrize('seed', [1, 2])
def test_random_faults_both_ways_never_a_false_claim(protocol: str, seed: int) -> None:
    """
    Hostile line in both directions, random commands, e-stops and re-arms: never a false claim.

    After the faults end and the controller falls silent, the device is at zero within
    hold + ramp-down, confirmed.
    """
    rng = random.Random(seed)
    rig = Rig(protocol)
    rig.start()
    faults = rig.device.faults
    for _ in range(3000):
        roll = rng.random()
        if roll < 0.02:
            faults.command_kind = rng.choice(['any', 'stop', 'update', 'zero_update'])
            setattr(faults, rng.choice(['drop_commands', 'corrupt_commands',
                                        'refuse_commands']), rng.randint(1, 3))
        elif roll < 0.03:
            faults.drop_acks = not faults.drop_acks and rng.random() < 0.3
        elif roll < 0.04:
            faults.corrupt_replies = not faults.corrupt_replies and rng.random() < 0.3
        elif roll < 0.045:
            rig.core.emergency_stop(rig.t)
        elif roll < 0.06:
            rig.core.rearm(rig.t)
        width = [rng.choice([0.0, 50.0, 150.0, 300.0])] * 8 if rng.random() < 0.9 else None
        rig.advance(loopback_rig.DT, width, CURRENT if width else None, check=rig.check_claims)
    faults.drop_acks = faults.corrupt_replies = False
    faults.drop_commands = faults.corrupt_commands = faults.refuse_commands = 0
    config = rig.envelope.config
    rig.advance(config.command_timeout_s + config.hold_s + config.ramp_down_s + 0.3,
                check=rig.check_claims)
    assert rig.delivered() == ZERO
    assert rig.core.output_confirmed() and rig.core.delivered()[0] == ZERO
    assert rig.device.commands_dropped + rig.device.commands_corrupted > 0


def test_a_late_sciencemode1_answer_and_a_lost_update_are_put_right_by_the_keep_alive() -> None:
    """
    The one false claim ScienceMode1 allows, and its bound.

    An answer later than the ack timeout is taken for the next packet's (no packet numbers):
    if that next packet, a zero, was lost, the link believes zero while the device goes on. The
    keep-alive writes the output again within ``keepalive_s``: the device is at zero, and the
    false claim lasted no longer than that.
    """
    rig = stimulating('sciencemode1')
    rig.device.faults.ack_delay_s = 0.3          # later than the 0.2 s ack timeout
    rig.advance(0.25, [300.0] * 8, CURRENT, check=rig.check_claims)
    rig.device.faults.command_kind = 'zero_update'
    rig.device.faults.drop_commands = 1
    rig.command(ZERO, CURRENT)
    false = []

    def count() -> None:
        try:
            rig.check_claims()
        except AssertionError:
            false.append(rig.wall)
    rig.advance(1.5, check=count)
    assert rig.delivered() == ZERO
    assert false, 'the scenario did not produce the false claim it is about'
    assert false[-1] - false[0] <= rig.link.config.keepalive_s + rig.link.config.ack_timeout_s


def test_the_stop_after_a_device_init_is_repaired_if_that_init_was_no_reset() -> None:
    """ScienceMode2: an Init while stimulating (stale, no reset behind it), its Stop lost."""
    rig = stimulating('sciencemode2')
    assert rig.delivered()[0] == 200.0
    rig.device.faults.command_kind = 'stop'
    rig.device.faults.drop_commands = 1
    rig.transport.inject(sm2.encode_packet(0, sm2.INIT, bytes([1])))
    rig.advance(0.5, check=rig.check_claims)
    assert rig.delivered() == ZERO and rig.link.faulted and 'reset' in rig.link.fault
    assert rig.device.watchdog_resets == 0        # the repaired Stop did it, not the watchdog


def test_a_device_that_refuses_every_stop_is_left_to_its_watchdog() -> None:
    """ScienceMode2 answers every Stop -8 (busy): each refused Stop would feed its watchdog."""
    rig = stimulating('sciencemode2')
    rig.device.faults.command_kind = 'stop'
    rig.device.faults.refuse_commands = 10 ** 6
    rig.core.emergency_stop(rig.t)
    time_until(rig, lambda: not any(rig.delivered()), 2.5, width=WIDTH, current=CURRENT)
    assert rig.device.watchdog_resets == 1 and 'watchdog' in rig.link.fault
    rig.advance(2.0, WIDTH, CURRENT, check=rig.check_claims)
    assert not any(rig.delivered()) and rig.core.output_confirmed()


def test_a_stale_init_while_the_emergency_stop_is_in_flight_does_not_confirm_it() -> None:
    """ScienceMode2: the e-stop's Stop is lost, and an Init (no reset) arrives before its ack."""
    rig = stimulating('sciencemode2')
    rig.device.faults.command_kind = 'stop'
    rig.device.faults.drop_commands = 1
    rig.core.emergency_stop(rig.t)
    assert rig.link.waiting and rig.delivered() == ON      # the Stop waits for its answer
    rig.transport.inject(sm2.encode_packet(0, sm2.INIT, bytes([1])))
    rig.advance(0.5, check=rig.check_claims)
    assert rig.delivered() == ZERO and rig.core.output_confirmed()
    assert rig.device.watchdog_resets == 0        # the repaired Stop did it, not the watchdog
