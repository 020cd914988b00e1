"""
Link, command filter, core and guardian logic against the in-process emulated device (no ROS).

Each row of the safety table (README.md) is shown here on the logic, and again over a real pty by
test_graph.py.
"""

from dataclasses import replace

from fes_common.testing import load_test_helper
from fes_stimulator import sciencemode1 as sm1
from fes_stimulator import sciencemode2 as sm2
from fes_stimulator.envelope import EnvelopeState
from fes_stimulator.guardian import IoStatus, LocalPort
from fes_stimulator.link import LinkState
from fes_stimulator.stimulator_core import CommandFilter, EnvelopeClock, FilterConfig
import pytest

loopback_rig = load_test_helper(__file__, 'loopback_rig')
Rig = loopback_rig.Rig
PROTOCOLS = loopback_rig.PROTOCOLS
WIDTH_LIMITS = loopback_rig.WIDTH_LIMITS
CURRENT_LIMITS = loopback_rig.CURRENT_LIMITS
STANDING = loopback_rig.STANDING
DT = loopback_rig.DT


@pytest.fixture(params=PROTOCOLS)
def rig(request) -> Rig:
    return Rig(request.param)


def test_handshake_and_tracking(rig: Rig) -> None:
    rig.advance(1.0)
    assert rig.link.state == LinkState.READY and not rig.link.faulted
    rig.start()
    rig.advance(0.2, [1000.0] * 8, [100.0] * 8)
    # Delivered: the command clamped to each channel's limit; unmapped channels off.
    assert rig.device.delivering.pulse_width_us == WIDTH_LIMITS
    assert rig.device.delivering.current_ma == [min(100.0, c) if w else 0.0
                                                for w, c in zip(WIDTH_LIMITS, CURRENT_LIMITS)]
    assert not rig.core.output_confirmed()    # the last command's packet: answer not yet read
    rig.step(0.0)
    assert rig.core.delivered()[0] == WIDTH_LIMITS and rig.core.output_confirmed()
    assert rig.link.counters.missing_acks == 0 and rig.link.counters.crc_errors == 0


def test_every_accepted_command_is_written_at_once(rig: Rig) -> None:
    rig.start()
    for value in (100.0, 100.0, 150.0):
        rig.t += 0.05  # time for the rate bound to allow the step, but no tick
        rig.wall += 0.05
        rig.transport.t_s = rig.wall
        before = len(rig.transport.wire)
        assert rig.command([value] * 8, [50.0] * 8) == ''
        assert len(rig.transport.wire) > before  # written before any tick
        assert rig.delivered()[0] == value


def test_commands_while_inactive_are_never_executed(rig: Rig) -> None:
    rig.advance(1.0)
    rig.core.set_phase(rig.t, STANDING)
    assert rig.command([200.0] * 8, [50.0] * 8) == 'stimulator is not active'
    rig.core.activate(rig.t)
    rig.advance(0.5)
    assert rig.delivered() == [0.0] * 8


def test_silence_holds_then_ramps_down(rig: Rig) -> None:
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    last_command = rig.t
    rig.advance(0.5)      # 0.1 s timeout + 0.4 s of the 0.5 s hold
    assert rig.delivered()[0] == 200.0 and rig.envelope.state == EnvelopeState.HOLDING
    rig.advance(0.6)      # 0.5 s into the 1 s ramp (hold ends 0.6 s after the last command)
    assert rig.envelope.state == EnvelopeState.RAMPING_DOWN
    assert rig.delivered()[0] == pytest.approx(200.0 * (1 - (rig.t - last_command - 0.6)),
                                               abs=2.0)
    rig.advance(0.6)
    assert rig.delivered() == [0.0] * 8


def test_emergency_stop_writes_stop_at_once_and_latches(rig: Rig) -> None:
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    before = len(rig.transport.wire)
    assert rig.core.emergency_stop(rig.t)
    stop = bytes(rig.transport.wire[before:])
    assert rig.core.delivered()[0] == [min(200.0, w) for w in WIDTH_LIMITS]  # not yet confirmed
    assert not rig.core.output_confirmed()
    if rig.link.config.protocol == 'sciencemode1':
        assert stop == sm1.encode_stop()
    else:
        (packet,) = sm2.PacketParser().feed(stop)
        assert packet.command == sm2.STOP_CHANNEL_LIST_MODE
    assert rig.delivered() == [0.0] * 8  # the device executed Stop before any tick
    rig.step()
    assert rig.core.delivered()[0] == [0.0] * 8 and rig.core.output_confirmed()   # its answer read
    rig.advance(0.2, [200.0] * 8, [50.0] * 8)
    assert rig.delivered() == [0.0] * 8 and rig.envelope.state == EnvelopeState.ESTOP
    ok, _ = rig.core.rearm(rig.t)
    assert ok
    rig.advance(0.1)
    assert rig.delivered() == [0.0] * 8  # nothing sent before the re-arm is executed
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0


def test_phase_estop_and_wrong_phase(rig: Rig) -> None:
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    assert rig.core.command(rig.t, rig.t, 'test', 4, 10 ** 6, [250.0] * 8, [50.0] * 8) \
        .startswith('phase 4 is not')
    rig.core.set_phase(rig.t, 7)
    assert rig.delivered() == [0.0] * 8 and rig.envelope.state == EnvelopeState.ESTOP
    # Re-arm is allowed while the phase is ESTOP (the supervisor's RESET waits for it), but
    # every command is refused and the output stays zero until the phase leaves ESTOP.
    assert rig.core.rearm(rig.t)[0]
    rig.sequence += 1
    assert rig.core.command(rig.t, rig.t, 'test', 7, rig.sequence, [250.0] * 8,
                            [50.0] * 8).startswith('phase is ESTOP')
    rig.core.set_phase(rig.t, 7)     # the latched phase again: no new latch, still refused
    assert rig.envelope.state != EnvelopeState.ESTOP
    rig.advance(0.2)
    for _ in range(20):
        rig.step(node=False)
        rig.sequence += 1
        rig.core.command(rig.t, rig.t, 'test', 7, rig.sequence, [250.0] * 8, [50.0] * 8)
    assert rig.delivered() == [0.0] * 8
    rig.core.set_phase(rig.t, STANDING)
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0


def test_stimulation_error_latches_a_fault(rig: Rig) -> None:
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    rig.transport.inject(rig.device.stimulation_error(sm2.ERROR_ELECTRODE, rig.t))
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert rig.envelope.state == EnvelopeState.FAULT
    assert rig.delivered() == [0.0] * 8
    assert rig.core.device_state() == 4 and rig.link.counters.device_errors >= 1
    rig.step(0.0)
    assert rig.core.delivered()[0] == [0.0] * 8 and rig.core.output_confirmed()
    assert rig.core.rearm(rig.t)[0]
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0 and not rig.link.faulted


@pytest.mark.parametrize('protocol, fault', [
    ('sciencemode1', 'corrupt_replies'), ('sciencemode1', 'drop_acks'),
    ('sciencemode2', 'corrupt_replies'), ('sciencemode2', 'drop_acks'),
    # A late ScienceMode1 answer carries no packet number: it is taken for the next packet's
    # (README, "What confirmed means"), so only ScienceMode2 can tell it is late.
    ('sciencemode2', 'ack_delay_s')])
def test_bad_acks_latch_a_fault(protocol: str, fault: str) -> None:
    rig = Rig(protocol)
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    setattr(rig.device.faults, fault, 0.5 if fault == 'ack_delay_s' else True)
    # ScienceMode1 lets one Update wait at a time: three missing answers take 3 x 0.2 s.
    rig.advance(0.8, [200.0] * 8, [50.0] * 8)
    assert rig.envelope.state == EnvelopeState.FAULT
    assert rig.delivered() == [0.0] * 8
    counters = rig.link.counters
    assert counters.crc_errors if fault == 'corrupt_replies' else counters.missing_acks


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_answers_late_within_the_ack_timeout_are_fine(protocol: str) -> None:
    rig = Rig(protocol)
    rig.start()
    rig.device.faults.ack_delay_s = 0.1           # the ack timeout is 0.2 s
    rig.advance(1.0, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0 and not rig.link.faulted
    assert rig.link.counters.missing_acks == 0


def test_vanished_and_returning_port(rig: Rig) -> None:
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    rig.transport.broken = OSError('Input/output error')
    rig.vanished = True
    rig.advance(0.5, [200.0] * 8, [50.0] * 8)
    assert rig.link.state == LinkState.DISCONNECTED and rig.core.device_state() == 0
    assert rig.envelope.state == EnvelopeState.FAULT
    assert not rig.core.rearm(rig.t)[0]
    rig.device.__init__(rig.wall)  # the device comes back powered up
    rig.vanished = False
    rig.advance(6.0)          # back-off doubles from 0.25 s; SM2 waits for the device's Init
    assert rig.link.connected and rig.link.counters.reconnects == 1 and rig.opens >= 2
    assert rig.envelope.state == EnvelopeState.FAULT  # still latched: re-arm required
    assert rig.core.rearm(rig.t)[0]
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0


def test_sm2_keepalive_keeps_the_device_watchdog_fed() -> None:
    rig = Rig('sciencemode2')
    rig.advance(1.0)
    rig.advance(5.0)          # linked, stopped, no commands for 5 s: only the Watchdog
    assert rig.device.watchdog_resets == 0 and rig.link.connected
    packets = sm2.PacketParser().feed(bytes(rig.transport.wire))
    assert sum(p.command == sm2.WATCHDOG for p in packets) >= 5.0 / 0.3 - 2
    rig.start()
    before = len(rig.transport.wire)
    rig.advance(5.0)          # stimulating (at zero), no commands: the output itself again
    assert rig.device.watchdog_resets == 0 and not rig.link.faulted
    packets = sm2.PacketParser().feed(bytes(rig.transport.wire[before:]))
    assert sum(p.command == sm2.START_CHANNEL_LIST_MODE for p in packets) >= 5.0 / 0.3 - 2


def test_sm2_device_reset_while_stimulating_is_a_fault() -> None:
    rig = Rig('sciencemode2')
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    rig.transport.inject(sm2.encode_init(0))
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    assert rig.envelope.state == EnvelopeState.FAULT and 'reset' in rig.link.fault


def test_command_filter_rules() -> None:
    command_filter = CommandFilter(FilterConfig(max_age_s=0.1, new_stream_after_s=1.0))
    assert command_filter.check(0.0, 0.0, 'a', 2, 1) == 'no phase received yet'
    command_filter.phase = 2
    assert command_filter.check(0.0, 0.0, 'a', 3, 1).startswith('phase 3')
    assert command_filter.check(1.0, 0.8, 'a', 2, 1).startswith('stale')
    assert command_filter.check(1.0, 1.2, 'a', 2, 1).startswith('stale')  # from the future
    assert command_filter.check(1.0, 1.0, 'a', 2, 5) == ''
    assert command_filter.check(1.01, 1.01, 'a', 2, 5).startswith('out of order')
    assert command_filter.check(1.02, 1.02, 'a', 2, 4).startswith('out of order')
    assert command_filter.check(1.03, 1.03, 'a', 2, 7) == ''   # gaps are fine
    assert command_filter.check(1.04, 1.04, 'b', 2, 0) == ''   # another source
    # After a silence longer than new_stream_after_s a restarted source may begin again.
    assert command_filter.check(2.5, 2.5, 'a', 2, 0) == ''
    # Sequence wrap-around.
    assert command_filter.check(2.51, 2.51, 'a', 2, 2 ** 32 - 1).startswith('out of order')
    command_filter._last['c'] = (2 ** 32 - 1, 2.5)
    assert command_filter.check(2.52, 2.52, 'c', 2, 0) == ''


def test_envelope_clock_follows_node_clock_and_guards_a_stall() -> None:
    clock = EnvelopeClock(stall_s=0.5)
    assert clock.now(100.0, 0.0) == 100.0
    assert clock.now(100.01, 0.01) == pytest.approx(100.01)   # follows the node clock
    assert clock.now(105.0, 0.02) == pytest.approx(105.0)     # faster than real time is fine
    assert clock.now(105.0, 0.4) == pytest.approx(105.0)      # not advancing, not yet a stall
    # Stalled for 1.0 s of wall time: the whole silence counts, then each wall step.
    assert clock.now(105.0, 1.02) == pytest.approx(106.0) and clock.stalled
    assert clock.now(105.0, 1.52) == pytest.approx(106.5)
    # The node clock resumes: the envelope time goes on at its rate, from where it is.
    assert clock.now(105.5, 1.53) == pytest.approx(107.0)
    assert not clock.stalled
    assert clock.now(105.6, 1.54) == pytest.approx(107.1)
    assert clock.now(105.4, 1.55) == pytest.approx(107.1)     # a clock going back: no change


def test_stalled_clock_still_ramps_down() -> None:
    """With /clock stopped, the envelope time goes on with the wall clock: a ramp-down follows."""
    rig = Rig('sciencemode2')
    rig.start()
    clock = EnvelopeClock(stall_s=0.5)
    sim = rig.t
    for _ in range(20):
        sim += DT
        rig.step(node=False)
        t = clock.now(sim, rig.wall)
        rig.core.tick(t)
        rig.core.command(t, sim, 'test', STANDING, int(sim * 1e3), [200.0] * 8, [50.0] * 8)
    assert rig.delivered()[0] == 200.0
    for _ in range(int(3.0 / DT)):   # the sim clock stalls; 3 s of wall time pass
        rig.step(node=False)
        rig.core.tick(clock.now(sim, rig.wall))
    assert clock.stalled and rig.delivered() == [0.0] * 8


def test_answers_in_flight_at_a_fault_do_not_fault_the_restart() -> None:
    """Updates sent just before a StimulationError are answered -3 after the re-arm: ignored."""
    rig = Rig('sciencemode2')
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    # The device stops (error) while an update is in flight: the update is answered -3, and
    # that answer reaches the host after the error packet and after the re-arm.
    error = rig.device.stimulation_error(sm2.ERROR_ELECTRODE, rig.wall)
    rig.device.faults.ack_delay_s = 0.05
    rig.t += DT
    rig.wall += DT
    rig.transport.t_s = rig.wall
    rig.command([201.0] * 8, [50.0] * 8)
    rig.transport.inject(error)
    rig.step(0.0)
    assert rig.envelope.state == EnvelopeState.FAULT
    rig.device.faults.ack_delay_s = 0.0
    assert rig.core.rearm(rig.t)[0]
    rig.advance(0.3, [200.0] * 8, [50.0] * 8)
    assert rig.envelope.state == EnvelopeState.TRACKING, rig.link.fault
    assert rig.delivered()[0] == 200.0


def test_current_density_warning() -> None:
    """Above 2 mA/cm^2 rms a channel is reported; the figure is I sqrt(2 pw f) / area."""
    rig = Rig('sciencemode2')
    rig.core.electrode_area_cm2 = [50.0, 1.0, 50.0, 50.0, 50.0, 50.0, 50.0, 50.0]
    rig.start()
    rig.advance(0.1, [250.0] * 8, [100.0] * 8)
    density = rig.core.current_density()
    # channel 2: 100 mA x sqrt(2 x 250e-6 s x 20 Hz) = 10 mA rms over 1 cm^2
    assert density[1] == pytest.approx(10.0)
    assert density[0] == pytest.approx(10.0 / 50.0)
    assert rig.core.density_warnings() == [1]


@pytest.mark.parametrize('code, text', [
    (sm2.ERROR_EMERGENCY_SWITCH, 'emergency switch activated or not connected'),
    (sm2.ERROR_ELECTRODE, 'electrode error'), (sm2.ERROR_MODULE, 'stimulation module error')])
def test_sm2_stimulation_error_codes_are_reported(code: int, text: str) -> None:
    rig = Rig('sciencemode2')
    rig.start()
    rig.advance(0.1, [200.0] * 8, [50.0] * 8)
    rig.transport.inject(rig.device.stimulation_error(code, rig.t))
    rig.advance(0.05)
    assert rig.envelope.state == EnvelopeState.FAULT
    assert rig.envelope.reason == f'StimulationError: {text}'


def test_link_timing_runs_on_the_wall_clock_of_the_device_io() -> None:
    """Sim time 20x faster than real time must not make the device's acks 'missing'."""
    rig = Rig('sciencemode2', command_timeout_s=5.0)
    rig.start()
    rig.device.faults.ack_delay_s = 0.05        # well inside the 0.2 s ack timeout, in wall time
    for _ in range(200):
        rig.t += 0.1                             # sim time: the node's clock
        rig.wall += 0.005                        # wall time: the device and its I/O
        rig.transport.t_s = rig.wall
        rig.port.tick(rig.wall)
        rig.core.tick(rig.t)
        rig.command([200.0] * 8, [50.0] * 8)
    assert rig.link.counters.missing_acks == 0 and not rig.link.faulted
    assert rig.delivered()[0] == 200.0


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_every_command_gets_exactly_one_write(protocol: str) -> None:
    """Accepted, rejected, or with no channel list running: one packet per command."""
    rig = Rig(protocol)
    rig.advance(1.0)
    sent = rig.link.counters.packets_sent
    # Not active yet: rejected, answered with a harmless packet, nothing delivered.
    assert rig.command([200.0] * 8, [50.0] * 8) == 'stimulator is not active'
    assert rig.link.counters.packets_sent == sent + 1
    assert rig.delivered() == [0.0] * 8
    rig.start()
    rig.advance(0.2, [150.0] * 8, [50.0] * 8)
    for width in ([100.0] * 8, [150.0] * 8):
        sent = rig.link.counters.packets_sent
        rig.sequence += 1
        assert rig.core.command(rig.t, rig.t, 'test', STANDING, rig.sequence, width,
                                [50.0] * 8) == ''
        assert rig.link.counters.packets_sent == sent + 1
    # A wrong-phase command while stimulating re-sends the safe output, it does not stop it.
    sent = rig.link.counters.packets_sent
    before = list(rig.delivered())
    assert before[0] > 0.0
    rig.sequence += 1
    assert rig.core.command(rig.t, rig.t, 'test', STANDING + 1, rig.sequence, [300.0] * 8,
                            [50.0] * 8).startswith('phase')
    assert rig.link.counters.packets_sent == sent + 1
    assert rig.delivered() == before
    # After an emergency stop the channel list is stopped: answered, never restarted.
    rig.core.emergency_stop(rig.t)
    sent = rig.link.counters.packets_sent
    rig.sequence += 1
    assert rig.core.command(rig.t, rig.t, 'test', STANDING, rig.sequence, [300.0] * 8,
                            [50.0] * 8) != ''
    assert rig.link.counters.packets_sent == sent + 1
    rig.advance(0.1)
    assert rig.delivered() == [0.0] * 8 and rig.link.state == LinkState.READY


def test_staleness_is_judged_on_the_node_clock() -> None:
    """After a stall the envelope time is ahead; a fresh command is not stale for that."""
    command_filter = CommandFilter(FilterConfig(max_age_s=0.1))
    command_filter.phase = STANDING
    # Envelope time 3 s ahead of the node clock after a stall; the stamp is on the node clock.
    assert command_filter.check(13.0, 10.0, 'a', STANDING, 1, clock_s=10.02) == ''
    assert command_filter.check(13.01, 10.0, 'a', STANDING, 2, clock_s=10.5).startswith('stale')


class FlippingPort(LocalPort):
    """A device I/O whose status changes between any two reads (its reader thread's work)."""

    def __init__(self, guardian, clock, statuses) -> None:
        super().__init__(guardian, clock)
        self.statuses = statuses
        self.reads = 0

    def status(self) -> IoStatus:
        self.reads += 1
        return self.statuses[self.reads % 2]


def test_the_state_report_comes_from_one_status_of_the_device_io() -> None:
    """Confirmed zero (message 4), then a rise to 200 us acknowledged (message 5)."""
    rig = Rig('sciencemode2')
    rig.start()
    rig.core._seq = 5
    zero = IoStatus(link_state=3, known=True, running=True, confirmed=True, node_seq=4)
    rise = replace(zero, width=[200] * 8, current=[50] * 8, node_seq=5)
    for first in (0, 1):
        port = FlippingPort(rig.guardian, lambda: rig.wall, [zero, rise])
        port.reads = first
        rig.core.port = port
        report = rig.core.report()
        assert report.io in (zero, rise)
        confirmed = report.io is rise               # message 5 is the latest one sent
        assert report.output_confirmed == confirmed
        assert report.pulse_width_us == [float(w) for w in report.io.width]
        assert report.current_density_ma_cm2 == rig.core.current_density(report.io)
