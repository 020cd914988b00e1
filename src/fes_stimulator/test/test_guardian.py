"""
The device I/O guardian: its guards, its loop over a socket, and the real process on a pty.

The wall-clock guards on the logic, the loop with a socket pair, and the real process against an
emulated device on a pty; no ROS.

The node falling behind (no messages: a blocked executor, a DDS stall), the node stopped
(SIGSTOP), the node gone (its socket closed), each judged on what the device delivers.
"""

from dataclasses import replace
import json
import os
import select
import signal
import socket
import threading
import time
from typing import List, Tuple

from fes_common.contract import DEVICE_LIMITS
from fes_common.testing import load_test_helper, wait_for
from fes_stimulator import guardian as guardian_module
from fes_stimulator.device_emulator import make_device
from fes_stimulator.envelope import EnvelopeState
from fes_stimulator.guardian import (Guardian, GuardianConfig, IoStatus, LocalPort,
                                     process_stopped, serve)
from fes_stimulator.guardian_client import GuardianProcess
from fes_stimulator.link import LinkConfig, LinkState, StimulatorLink
from fes_stimulator.log_writer import BackgroundLog
from fes_stimulator.pty_device import PtyDevice
from fes_stimulator.silence_bound import SilenceBound
from fes_stimulator.transport import LoopbackTransport
import pytest

loopback_rig = load_test_helper(__file__, 'loopback_rig')
Rig = loopback_rig.Rig
PROTOCOLS = loopback_rig.PROTOCOLS
DT = loopback_rig.DT
WIDTH = [200.0] * 8
CURRENT = [50.0] * 8
ZERO = [0.0] * 8


def test_silence_bound_holds_then_ramps_and_never_rises() -> None:
    bound = SilenceBound(command_timeout_s=0.125, hold_s=0.5, ramp_down_s=1.0,
                         min_pulse_width_us=10.0)   # binary fractions: exact ramp times
    assert bound.limit(0.0, [200.0], [50.0]) == ([0.0], [0.0])   # nothing before a command
    bound.fresh(1.0)
    assert bound.limit(1.05, [300.0], [50.0]) == ([300.0], [50.0])   # tracking
    assert bound.limit(1.2, [300.0], [50.0]) == ([300.0], [50.0])    # held at this level...
    assert bound.limit(1.3, [400.0], [60.0]) == ([300.0], [50.0])    # ...and never above it
    assert bound.state == 'holding'
    assert bound.limit(1.625 + 0.25, [300.0], [50.0]) == ([225.0], [50.0])   # a quarter down
    assert bound.limit(1.625 + 0.25, [100.0], [50.0]) == ([100.0], [50.0])   # lower passes
    assert bound.limit(1.625 + 0.99, [300.0], [50.0]) == ([0.0], [0.0])      # under 10 us: off
    assert bound.limit(1.625 + 1.0, [300.0], [50.0]) == ([0.0], [0.0]) and bound.state == 'silent'
    bound.fresh(3.0)
    assert bound.limit(3.0, [300.0], [50.0]) == ([300.0], [50.0])


def ramp_line(t_s: float, last_fresh_s: float, level: float, rig: Rig) -> float:
    """Return the envelope's silence line: hold until timeout + hold, then linear to zero."""
    config = rig.envelope.config
    ramp = t_s - last_fresh_s - config.command_timeout_s - config.hold_s
    return level if ramp <= 0 else level * max(0.0, 1.0 - ramp / config.ramp_down_s)


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_a_node_that_falls_silent_is_held_then_ramped_down_on_the_wall_clock(
        protocol: str) -> None:
    """No message for 3 s (a blocked executor): on the wire, hold, then the ramp; no cut."""
    rig = loopback_rig.stimulating(protocol)
    last_fresh = rig.wall
    trace: List[Tuple[float, float]] = []
    rig.advance(3.0, node=False,
                check=lambda: trace.append((rig.wall, rig.delivered()[0])))
    for t_s, width in trace:
        line = ramp_line(t_s, last_fresh, 200.0, rig)
        assert line - 10.0 - 2.0 * DT * 200.0 <= width <= line + 1.0, (t_s - last_fresh, width)
    assert trace[-1][1] == 0.0 and rig.guardian.limited is False or trace[-1][1] == 0.0
    assert not rig.link.faulted and rig.device.watchdog_resets == 0
    assert len({w for _, w in trace if 0 < w < 200}) >= 20        # a ramp, not a cut
    # The node comes back: its envelope has timed out as well; commands resume from zero.
    rig.advance(0.3, WIDTH, CURRENT)
    assert rig.delivered()[0] == 200.0 and rig.envelope.state == EnvelopeState.TRACKING


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_a_node_that_is_gone_is_ramped_down_and_stopped_within_a_second(protocol: str) -> None:
    rig = loopback_rig.stimulating(protocol)
    gone = rig.wall
    rig.guardian.node_lost(rig.wall)
    widths = []
    while not rig.guardian.finished:
        assert rig.wall - gone < 1.0
        rig.step(node=False)
        widths.append(rig.delivered()[0])
    assert rig.delivered() == ZERO and not rig.device.delivering.frequency_hz[0]
    assert len({w for w in widths if 0 < w < 200}) >= 10    # ramped over orphan_ramp_s
    stopped_at = gone + DT * next(i for i, w in enumerate(widths) if w == 0)
    assert stopped_at - gone <= rig.guardian.config.orphan_ramp_s + 2 * DT
    assert rig.link.state == LinkState.DISCONNECTED          # the port released


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_a_stopped_node_is_ramped_down_and_a_fault_latched_until_re_armed(
        protocol: str) -> None:
    rig = loopback_rig.stimulating(protocol)
    rig.node_stopped = True            # SIGSTOP: no message, and the kernel says 'T'
    stopped = rig.wall
    rig.advance(1.0, node=False)
    assert rig.delivered() == ZERO
    status = rig.core.io
    assert status.faulted and 'stopped' in status.fault and status.orphaned
    assert not rig.guardian.finished   # it may come back: the guardian waits for it
    # SIGCONT: the node sees the fault, and only a re-arm resumes stimulation.
    rig.node_stopped = False
    rig.advance(0.2, WIDTH, CURRENT)
    assert rig.envelope.state == EnvelopeState.FAULT and rig.delivered() == ZERO
    assert rig.core.rearm(rig.t)[0]
    rig.advance(0.3, WIDTH, CURRENT)
    assert rig.delivered()[0] == 200.0 and not rig.core.io.orphaned
    assert stopped < rig.wall


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_a_quiet_node_that_is_not_stopped_is_left_to_the_silence_bound(protocol: str) -> None:
    """A DDS stall holds the interpreter lock: no heartbeat, but the process is not stopped."""
    rig = loopback_rig.stimulating(protocol)
    rig.advance(0.5, node=False)      # past the heartbeat timeout, still inside the hold
    assert rig.delivered()[0] == 200.0 and not rig.core.io.orphaned


def test_lockstep_faster_than_real_time_is_never_limited_by_the_wall_clock_bound() -> None:
    """Sim time 5x wall time: the envelope ramps first, so every packet is the node's own."""
    rig = Rig('sciencemode2')
    rig.start()
    for phase_s, width in ((0.5, WIDTH), (2.0, None), (0.5, WIDTH)):
        steps = int(phase_s / (5 * DT))
        for _ in range(steps):
            rig.t += 5 * DT                 # sim
            rig.wall += DT                  # wall
            rig.transport.t_s = rig.wall
            rig.port.tick(rig.wall)
            rig.core.tick(rig.t)
            if width is not None:
                rig.command(width, CURRENT)
            assert not rig.guardian.limited
    assert rig.delivered()[0] == 200.0


def test_serve_takes_messages_reports_status_and_ends_when_the_node_goes() -> None:
    """The guardian's loop over a socket pair, with the device in-process."""
    device = make_device('sciencemode2')
    transport = LoopbackTransport(device)
    config = GuardianConfig(LinkConfig('sciencemode2', [0, 1]), 'loopback', 0.1, 0.5, 1.0,
                            DEVICE_LIMITS['sciencemode2'].min_pulse_width_us)
    link = StimulatorLink(config.link, lambda: transport)
    guardian = Guardian(config, link)

    def clock() -> float:
        transport.t_s = time.monotonic()
        return transport.t_s
    transport.t_s = time.monotonic()
    device.__init__(transport.t_s)
    node, theirs = socket.socketpair()
    thread = threading.Thread(target=serve, args=(theirs, guardian, clock), daemon=True)
    thread.start()
    reader = node.makefile('rb')

    def status() -> IoStatus:
        while True:
            line = reader.readline()
            assert line, 'the guardian closed the socket'
            current = IoStatus(**json.loads(line))
            if select.select([node], [], [], 0)[0] == []:
                return current

    def send(message: dict) -> None:
        node.sendall((json.dumps(message) + '\n').encode())
    assert wait_for(lambda: status().connected, 5.0)
    send({'op': 'arm', 'id': 1})
    send({'op': 'output', 'w': [150, 120] + [0] * 6, 'c': [40, 40] + [0] * 6, 'fresh': True,
          'answer': True})
    assert wait_for(lambda: status().width[:2] == [150, 120] and status().confirmed, 5.0)
    assert device.delivering.pulse_width_us[:2] == [150.0, 120.0]
    node.sendall(b'not json\n')                 # ignored, not fatal
    send({'op': 'hb'})
    reader.close()
    node.close()                                # the node dies
    thread.join(5.0)
    assert not thread.is_alive() and guardian.finished
    assert device.delivering.pulse_width_us == ZERO


@pytest.mark.parametrize('values', [
    {'w': [200] * 7, 'c': [50] * 8},                        # seven channels
    {'w': [float('nan')] + [0] * 7, 'c': [50] * 8},          # NaN
    {'w': [600] + [0] * 7, 'c': [50] * 8},                   # above the device's 500 us
    {'w': [200] * 8, 'c': [-1] + [0] * 7},                   # negative
    {'w': [True] * 8, 'c': [50] * 8},                        # not numbers
    {'w': '200', 'c': [50] * 8}])
def test_a_malformed_output_message_is_refused_and_changes_nothing(values: dict) -> None:
    rig = Rig('sciencemode2')
    rig.start()
    rig.advance(0.2, WIDTH, CURRENT)
    before = list(rig.delivered())
    rig.port.send({'op': 'output', 'fresh': True, 'answer': True, **values})
    rig.step(0.0)
    assert rig.delivered() == before and rig.guardian.bad_messages == 1
    rig.port.send({'op': 'no such op'})
    assert rig.guardian.bad_messages == 2 and rig.core.io.bad_messages == 2


def test_values_off_the_wire_grid_are_put_on_it() -> None:
    """5.7 us on ScienceMode1 (0 or 10..500 us): off, not an encoder error in the guardian."""
    rig = Rig('sciencemode1')
    rig.start()
    rig.port.send({'op': 'output', 'w': [5.7, 20.9] + [0] * 6, 'c': [50, 50.5] + [0] * 6,
                   'fresh': True, 'answer': True})
    rig.step(0.0)
    assert rig.delivered()[:2] == [0.0, 20.0] and rig.device.delivering.current_ma[1] == 50.0
    assert rig.guardian.bad_messages == 0 and not rig.link.faulted


def test_process_stopped_reads_the_kernel_state() -> None:
    assert not process_stopped(os.getpid())
    assert not process_stopped(2 ** 22 + 12345)      # no such process


def guardian_stimulating(protocol: str, pty: PtyDevice, logs: List[str]) -> GuardianProcess:
    """Start a real guardian on ``pty``, arm it and have it deliver 200 us on channels 1-2."""
    config = GuardianConfig(LinkConfig(protocol, [0, 1]), pty.link, 0.1, 0.5, 2.0,
                            DEVICE_LIMITS[protocol].min_pulse_width_us)
    io = GuardianProcess(config, backoff_initial_s=0.05, log=logs.append)
    io.start()
    assert wait_for(lambda: io.status().connected, 20.0), (io.status(), logs)
    io.send({'op': 'arm', 'id': 1})
    io.send({'op': 'output', 'w': [200] * 2 + [0] * 6, 'c': [50] * 2 + [0] * 6,
             'fresh': True, 'answer': True})
    assert wait_for(lambda: pty.delivering[:2] == [200.0] * 2, 5.0)
    return io


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_the_guardian_process_stops_the_device_when_its_node_goes(
        protocol: str, tmp_path) -> None:
    """The real process on a pty: its node's socket closes (as at SIGKILL): Stop within 1 s."""
    pty = PtyDevice(protocol, str(tmp_path / 'device'))
    io = None
    try:
        io = guardian_stimulating(protocol, pty, [])
        assert wait_for(lambda: io.status().confirmed and io.status().width[:2] == [200] * 2,
                        5.0)
        gone = time.monotonic()
        io._sock.close()                   # what the kernel does to a SIGKILLed node's socket
        assert wait_for(lambda: pty.delivering == ZERO, 2.0)
        assert time.monotonic() - gone < 1.0
        assert io.process.wait(timeout=10.0) == 0   # and it exits, the port released
    finally:
        if io is not None and io.process.poll() is None:
            io.process.kill()
        pty.close()


@pytest.mark.parametrize('how', ['SIGKILL', 'SIGSTOP'])
def test_a_dead_or_stopped_guardian_is_restarted_and_its_successor_stops_the_device(
        how: str, tmp_path) -> None:
    """
    The guardian killed, or stopped, on ScienceMode1 (no watchdog): its successor sends Stop.

    A stopped one sends nothing for 1 s, so the node kills it first.
    """
    pty = PtyDevice('sciencemode1', str(tmp_path / 'device'))
    logs: List[str] = []
    io = None
    try:
        io = guardian_stimulating('sciencemode1', pty, logs)
        first = io.process.pid
        os.kill(first, getattr(signal, how))
        assert wait_for(lambda: not io.alive(), 5.0)
        assert pty.delivering[:2] == [200.0] * 2       # nobody stopped it yet
        if how == 'SIGSTOP':
            assert any('is stopped' in line for line in logs), logs
        assert wait_for(lambda: io.restart_if_dead(time.monotonic()), 5.0)
        assert io.process.pid != first and io.starts == 2
        assert wait_for(lambda: pty.delivering == ZERO, 20.0)   # a Python start-up
        assert wait_for(lambda: io.status().connected and not io.status().running, 5.0)
    finally:
        if io is not None:
            io.close()
        pty.close()


class RestartingPort(LocalPort):
    """The rig's in-process guardian, which can die and be replaced as the node replaces it."""

    def __init__(self, rig: Rig) -> None:
        super().__init__(rig.guardian, lambda: rig.wall)
        self.rig = rig

    def die_and_restart(self) -> None:
        """Kill the guardian; start a new one on the same port (before the node's next tick)."""
        self.deaths += 1
        self.last_death = 'its connection closed, exit code -9'
        rig = self.rig
        link = StimulatorLink(rig.link.config, rig._open)
        self.guardian = Guardian(replace(rig.guardian.config), link, lambda: False,
                                 rig.logs.append)
        rig.link, rig.guardian = link, self.guardian


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_a_guardian_that_dies_latches_a_fault_although_its_successor_runs(protocol: str) -> None:
    """The node restarts a dead guardian before its tick: the FAULT comes from the death."""
    rig = Rig(protocol)
    port = RestartingPort(rig)
    rig.port = rig.core.port = port
    rig.start()
    rig.advance(0.3, WIDTH, CURRENT)
    assert rig.delivered()[0] == 200.0
    port.die_and_restart()
    rig.step()
    assert rig.delivered() == ZERO                   # the successor's first act: a Stop
    rig.advance(1.0, WIDTH, CURRENT)       # the controller goes on commanding
    assert rig.envelope.state == EnvelopeState.FAULT and not rig.envelope.armed
    assert 'device I/O process died' in rig.envelope.reason
    assert rig.delivered() == ZERO and rig.core.io.connected
    assert rig.core.commands_rejected > 0            # nothing more is stimulated...
    rig.advance(0.5, WIDTH, CURRENT)
    assert rig.delivered() == ZERO
    ok, message = rig.core.rearm(rig.t)              # ...until the re-arm
    assert ok, message
    rig.advance(0.3, WIDTH, CURRENT)
    assert rig.envelope.state == EnvelopeState.TRACKING and rig.delivered()[0] == 200.0


@pytest.mark.parametrize('line', [
    b'{"op": "arm", "id": "x"}', b'{"op": "arm", "id": null}', b'{"op": "arm", "id": [1]}',
    b'{"op": "arm", "id": true}', b'{"op": "arm"}', b'{"op": ["arm"]}', b'{"op": null}',
    b'{"op": "stop", "seq": "7"}', b'{"op": "hb", "extra": 1}', b'[' * 100000,
    b'{"a": ' * 5000, b'null', b'[1, 2]', b'"output"', b'\xff\xfe'])
def test_a_malformed_message_is_counted_and_dropped_and_the_guardian_goes_on(
        line: bytes) -> None:
    rig = loopback_rig.stimulating('sciencemode2')
    before = list(rig.delivered())
    guardian_module._take(rig.guardian, line, rig.wall)
    assert rig.guardian.bad_messages == 1 and rig.guardian.arm_id == 1
    rig.advance(0.1, WIDTH, CURRENT)
    assert rig.delivered() == before and not rig.link.faulted    # it goes on, unchanged
    rig.core.emergency_stop(rig.t)
    rig.step()
    assert rig.delivered() == ZERO


def test_a_line_longer_than_the_bound_is_refused_and_the_buffer_stays_bounded() -> None:
    """An 8 MiB line in 64 KiB pieces between two good messages: refused, counted, bounded."""
    reader = guardian_module.MessageReader()
    good = b'{"op": "hb"}'
    chunks = [good + b'\n{"op": "output", "w": [' + b'1, ' * 100]
    chunks += [b'1, ' * 21845 + b'1'] * 128
    chunks += [b']}\n' + good + b'\n', good[:5], good[5:] + b'\n']
    lines: List[bytes] = []
    for chunk in chunks:
        lines += reader.feed(chunk)
        assert len(reader._partial) <= reader.max_bytes
    assert lines == [good] * 3 and reader.refused == 1
    exact = b'x' * reader.max_bytes
    assert reader.feed(exact + b'\n' + exact + b'y\n') == [exact] and reader.refused == 2


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_the_guardian_stops_the_device_while_its_stderr_is_a_full_pipe(protocol: str) -> None:
    """Nobody drains the guardian's stderr: its log drops lines, its ramp and Stop go on."""
    read_end, write_end = os.pipe()
    os.set_blocking(write_end, False)
    try:
        while True:
            os.write(write_end, b'x' * 4096)        # fill the pipe
    except BlockingIOError:
        pass
    os.set_blocking(write_end, True)                 # as the node's stderr: writes block
    log = BackgroundLog(write_end, capacity=4)
    try:
        log('the first line')
        assert wait_for(lambda: log._writing, 5.0)    # its thread waits in the full pipe
        for n in range(4 + 3):
            log(f'line {n}')
        assert log.dropped == 3 and log.pending() == 5
        rig = loopback_rig.stimulating(protocol)
        rig.guardian._log = log
        rig.guardian._log_dropped = lambda: log.dropped
        rig.guardian.node_lost(rig.wall)             # logs, ramps, latches and Stops
        rig.advance(1.0, node=False)
        assert rig.delivered() == ZERO and rig.guardian.finished
        assert log.dropped > 3 and rig.guardian.status().counters['log_lines_dropped'] > 3
        drained = b''
        os.set_blocking(read_end, False)
        while True:                                   # drain: the queued lines follow
            busy = log.pending()
            try:
                drained += os.read(read_end, 1 << 16)
            except BlockingIOError:
                if not busy:
                    break
                select.select([read_end], [], [], 0.05)
        assert drained.replace(b'x', b'') == b''.join(
            f'{text}\n'.encode() for text in ['the first line'] + [f'line {n}' for n in range(4)])
    finally:
        log.close(1.0)
        os.close(read_end)
        os.close(write_end)


@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_closing_writes_stop_until_the_device_confirms_it(protocol: str) -> None:
    """Every Stop lost for 1.5 s after the node asks to close: the guardian does not give up."""
    rig = loopback_rig.stimulating(protocol)
    rig.device.faults.command_kind = 'stop'
    rig.device.faults.drop_commands = 15         # Stops are written again every 0.1 s
    rig.guardian.close(rig.wall)
    finished_on: List[List[float]] = []

    def check() -> None:
        if rig.guardian.finished and not finished_on:
            finished_on.append(list(rig.delivered()))
    rig.advance(2.5, node=False, check=check)
    assert finished_on == [ZERO] and rig.guardian.stop_confirmed   # (ScienceMode2: its watchdog)
    assert rig.delivered() == ZERO


def test_a_port_error_after_the_node_is_gone_reopens_the_port_to_stop_the_device() -> None:
    """ScienceMode1 (no watchdog): the adapter re-enumerates while the guardian is orphaned."""
    rig = loopback_rig.stimulating('sciencemode1')
    rig.guardian.node_lost(rig.wall)
    rig.transport.broken = OSError('Input/output error')
    rig.step()
    assert not rig.guardian.finished and rig.delivered()[0] > 0
    rig.advance(2.0, node=False)              # reopened (back-off), its first act a Stop
    assert rig.opens == 2 and rig.delivered() == ZERO
    assert rig.guardian.finished and rig.guardian.stop_confirmed


def test_a_guardian_that_never_stimulated_closes_at_once_without_a_device() -> None:
    rig = Rig('sciencemode1')
    rig.vanished = True
    rig.advance(0.5)
    rig.guardian.close(rig.wall)
    rig.step()
    assert rig.guardian.finished and rig.guardian.stop_confirmed
