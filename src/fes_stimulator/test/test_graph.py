"""
Stimulator and emulator nodes over a pseudo-terminal, for both protocols (real executables).

Delivered pulses equal the commands after the envelope, each safety row, and a shorter fuzz
through the nodes.
"""

import math
import pathlib
import random

from diagnostic_msgs.msg import DiagnosticStatus
from fes_common.testing import load_test_helper, NodeProcess, wait_for
from fes_msgs.msg import StimulatorState
from fes_stimulator.stimulator_node import LINK_DOWN_LOG_PERIOD_S
import pytest

graph_rig = load_test_helper(__file__, 'graph_rig')
GraphRig = graph_rig.GraphRig
PROTOCOLS = ['sciencemode1', 'sciencemode2']
ZERO = [0.0] * 8


@pytest.mark.graph
@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_delivered_pulses_equal_commands_after_envelope(rclpy_context, ros_env, tmp_path,
                                                        protocol: str) -> None:
    with GraphRig(rclpy_context, ros_env, tmp_path, protocol) as rig:
        client = rig.client
        client.publish_phase(graph_rig.STANDING)
        rig.wait_stimulating()
        steps = [
            ([100.0, 120.0, 140.0, 160.0, 180.0, 150.0, 120.0, 90.0], [50.0] * 8),
            ([1000.0] * 8, [1000.0] * 8),                          # every limit
            ([319.7, 10.5, math.nan, 50.0, -3.0, math.inf, 179.9, 400.0],
             [109.9, 20.0, 30.0, 40.0, 120.0, 10.0, 60.5, 1.0]),     # hostile values
            ([250.0, 0.0, 200.0, 0.0, 250.0, 150.0, 0.0, 0.0],
             [80.0, 0.0, 70.0, 0.0, 90.0, 60.0, 0.0, 0.0]),
        ]
        for width, current in steps:
            expected = rig.settle(width, current)
            delivered = client.delivered
            for channel in range(8):
                assert delivered.pulse_width_us[channel] == expected[0][channel]
                assert delivered.current_ma[channel] == expected[1][channel]
                assert delivered.pulses_per_period[channel] == (1 if expected[0][channel] else 0)
                assert delivered.frequency_hz[channel] == pytest.approx(
                    20.0 if expected[0][channel] else 0.0)
        # No delivery ever exceeded a channel's limit.
        for delivery in client.deliveries:
            for channel in range(8):
                assert delivery.pulse_width_us[channel] <= graph_rig.WIDTH_LIMITS[channel]
                assert delivery.current_ma[channel] <= graph_rig.CURRENT_LIMITS[channel]
        state = client.state
        assert state.nonfinite_values > 0 and state.values_clamped > 0
        assert state.protocol == protocol and state.missing_acks == 0 and state.crc_errors == 0


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_safety_rows(rclpy_context, ros_env, tmp_path, protocol: str) -> None:
    """Each row of the safety table over the pty, in one graph (re-armed between rows)."""
    width, current = [200.0] * 8, [50.0] * 8
    with GraphRig(rclpy_context, ros_env, tmp_path, protocol) as rig:
        client = rig.client
        client.publish_phase(graph_rig.STANDING)
        rig.wait_stimulating()
        expected = rig.settle(width, current)

        # Silence of the controller: hold, then ramp down (not a cut) to zero.
        mark = client.mark()
        client.request = None
        client.wait_seen(lambda s: s.envelope_state == StimulatorState.ENVELOPE_HOLDING, mark)
        client.wait_seen(lambda s: s.envelope_state == StimulatorState.ENVELOPE_RAMPING_DOWN
                         and 0.0 < s.pulse_width_us[0] < expected[0][0], mark)
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 10.0)
        widths = [d.pulse_width_us[0] for d in client.deliveries]
        ramp = widths[max(i for i, w in enumerate(widths) if w == expected[0][0]):]
        assert len({w for w in ramp if 0 < w < expected[0][0]}) >= 5  # intermediate steps
        assert all(a >= b for a, b in zip(ramp, ramp[1:]))            # monotone down

        # Emergency stop: Stop sent by the service itself and confirmed, output zero, latched.
        rig.settle(width, current)
        response = client.trigger('emergency_stop')
        assert response.success and 'Stop confirmed by the device' in response.message
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 5.0)
        client.wait_state(lambda s: s.envelope_state == StimulatorState.ENVELOPE_ESTOP
                          and not s.armed)
        count = len(client.deliveries)
        received = client.state.commands_received
        client.wait_state(lambda s: s.commands_received > received + 20)  # commands go on...
        assert all(list(d.pulse_width_us) == ZERO for d in client.deliveries[count:])
        assert client.trigger('stimulator/rearm').success
        rig.settle(width, current)                                   # ...until re-armed

        # StimulationError (SM2: electrode error packet; SM1: the device refuses updates).
        assert client.trigger('stimulator_emulator/electrode_error').success
        state = client.wait_state(lambda s: s.envelope_state == StimulatorState.ENVELOPE_FAULT)
        assert state.device_state == StimulatorState.DEVICE_FAULT and state.device_errors >= 1
        if protocol == 'sciencemode2':
            assert 'StimulationError: electrode error' in state.fault
        # ... and on /diagnostics, as an ERROR of the stimulator's hardware id.
        assert wait_for(lambda: any(d.level == DiagnosticStatus.ERROR and d.message == state.fault
                                    and d.hardware_id == f'{protocol}:{rig.link}'
                                    for d in client.diagnostics), 5.0)
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 5.0)
        assert client.trigger('stimulator/rearm').success
        rig.settle(width, current)

        # Corrupted acks: counted, then a fault after max_consecutive_errors, and a Stop. The
        # device stops, but its answers are corrupt too: stim/state says unconfirmed, never zero.
        client.set_emulator(corrupt_replies=True)
        state = client.wait_state(lambda s: s.envelope_state == StimulatorState.ENVELOPE_FAULT)
        assert state.crc_errors >= 1 and 'link errors in a row' in state.fault
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 5.0)
        assert not client.state.output_confirmed and any(client.state.pulse_width_us)
        client.set_emulator(corrupt_replies=False)
        client.wait_state(lambda s: s.output_confirmed and not any(s.pulse_width_us))
        assert client.trigger('stimulator/rearm').success
        rig.settle(width, current)

        # Vanished and returning port: fault, reconnection with back-off, re-arm required.
        mark = client.mark()
        assert client.trigger('stimulator_emulator/disconnect').success
        client.wait_seen(lambda s: s.device_state == StimulatorState.DEVICE_DISCONNECTED
                         and s.envelope_state == StimulatorState.ENVELOPE_FAULT, mark)
        state = client.wait_state(lambda s: s.reconnects >= 1
                                  and s.device_state == StimulatorState.DEVICE_FAULT)
        assert state.envelope_state == StimulatorState.ENVELOPE_FAULT   # not re-armed by itself
        count = len(client.deliveries)
        client.wait_state(lambda s: s.commands_received > state.commands_received + 20)
        assert all(list(d.pulse_width_us) == ZERO for d in client.deliveries[count:])
        assert client.trigger('stimulator/rearm').success
        rig.settle(width, current)


@pytest.mark.graph
def test_emergency_switch_and_missing_acks_fault(rclpy_context, ros_env, tmp_path) -> None:
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2') as rig:
        client = rig.client
        client.publish_phase(graph_rig.STANDING)
        rig.wait_stimulating()
        rig.settle([200.0] * 8, [50.0] * 8)
        assert client.trigger('stimulator_emulator/emergency_switch').success
        state = client.wait_state(lambda s: s.envelope_state == StimulatorState.ENVELOPE_FAULT)
        assert state.fault == 'StimulationError: emergency switch activated or not connected'
        assert client.trigger('stimulator/rearm').success
        rig.settle([200.0] * 8, [50.0] * 8)
        client.set_emulator(ack_delay_s=3.0)   # later than link.ack_timeout_s
        state = client.wait_state(lambda s: s.envelope_state == StimulatorState.ENVELOPE_FAULT)
        assert state.missing_acks >= 3


@pytest.mark.graph
@pytest.mark.parametrize('overrides, name', [
    (['max_pulse_width_us:=[100.0, 100.0, 100.0]'], 'max_pulse_width_us'),
    (['link.reconnect_backoff_initial_s:=2.0', 'link.reconnect_backoff_max_s:=1.0'],
     "parameter 'link.reconnect_backoff_max_s'")])
def test_bad_parameter_fails_at_start_with_its_name(ros_env, tmp_path, overrides,
                                                    name: str) -> None:
    log = tmp_path / 'stimulator.log'
    arguments = ['-p', 'protocol:=sciencemode2']
    for override in overrides:
        arguments += ['-p', override]
    with NodeProcess('fes_stimulator', 'stimulator', ros_env, arguments, str(log)) as process:
        assert wait_for(lambda: process.process.poll() is not None, 20.0)
    assert process.process.returncode != 0
    assert name in log.read_text()


@pytest.mark.graph
def test_a_wrong_port_is_an_error_line_at_once(ros_env, tmp_path, capsys) -> None:
    """An ERROR naming the port within 1 s of configuring, then again on the retries, throttled."""
    log = tmp_path / 'stimulator.log'
    port = tmp_path / 'no_such_stimulator'
    with NodeProcess('fes_stimulator', 'stimulator', ros_env,
                     ['-p', 'protocol:=sciencemode2', '-p', f'port:={port}',
                      '-p', 'autostart:=true'], str(log)):
        # At once from the node, then from the device I/O process's own attempts.
        assert wait_for(lambda: log.read_text().count('device link down') >= 2,
                        4 * LINK_DOWN_LOG_PERIOD_S)
    lines = log.read_text().splitlines()

    def stamp_s(line: str) -> float:
        return float(line.split('] [')[1].split(']')[0])
    configured = next(line for line in lines if 'configured' in line)
    first = next(line for line in lines if 'does not exist' in line)
    retries = [line for line in lines if 'device link down' in line]
    for error in [first] + retries:
        assert error.startswith('[ERROR]') and str(port) in error, error
    # By the node's own log stamps: from its first attempt, not a later retry.
    assert stamp_s(first) - stamp_s(configured) < 1.0, (configured, first)
    # Every retry keeps saying so, throttled (not a line per 10 ms tick).
    gaps = [stamp_s(b) - stamp_s(a) for a, b in zip(retries, retries[1:])]
    assert all(gap > 0.9 * LINK_DOWN_LOG_PERIOD_S for gap in gaps), gaps
    with capsys.disabled():
        print(f'\nwrong port: error lines {stamp_s(first) - stamp_s(configured):.3f} s and '
              f'{stamp_s(retries[0]) - stamp_s(configured):.3f} s after configured, then every '
              f'{", ".join(f"{gap:.2f}" for gap in gaps)} s: {retries[0][:140]}')


@pytest.mark.graph
@pytest.mark.slow
def test_fuzz_through_the_nodes(rclpy_context, ros_env, tmp_path) -> None:
    """Hostile commands at 100 Hz through the real nodes; every delivery within the limits."""
    rng = random.Random(11)
    hostile = [math.nan, math.inf, -math.inf, -1.0, 0.0, 5.0, 1e9, 3.4e38, 499.0, 501.0]
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2') as rig:
        client = rig.client
        client.publish_phase(graph_rig.STANDING)
        rig.wait_stimulating()

        def hostile_command() -> tuple:
            return ([rng.choice(hostile + [rng.uniform(0, 600)]) for _ in range(8)],
                    [rng.choice(hostile + [rng.uniform(0, 200)]) for _ in range(8)])

        client.request_source = hostile_command   # a new hostile command every 10 ms
        state = client.wait_state(lambda s: s.commands_received >= 400, 60.0)
        client.request_source = None
        assert len(client.deliveries) >= 100
        for delivery in client.deliveries:
            for channel in range(8):
                assert delivery.pulse_width_us[channel] <= graph_rig.WIDTH_LIMITS[channel]
                assert delivery.current_ma[channel] <= graph_rig.CURRENT_LIMITS[channel]
        assert state.nonfinite_values > 0 and state.values_clamped > 0
        assert state.envelope_state != StimulatorState.ENVELOPE_FAULT, state.fault


@pytest.mark.graph
def test_sim_time_and_a_stalled_clock(rclpy_context, ros_env, tmp_path) -> None:
    """On /clock the nodes use sim time; if /clock stops while stimulating, it still ramps down."""
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2', sim_time=True) as rig:
        client = rig.client
        client.sim_time = 1000.0
        client.clock_running = True
        client.publish_phase(graph_rig.STANDING)
        rig.wait_stimulating()
        rig.settle([200.0] * 8, [50.0] * 8)
        stamp = client.delivered.header.stamp.sec
        assert 1000 <= stamp < 1000 + 1000   # the emulator stamps with its (sim) node clock
        # /clock stops, and so do the commands: sim time is frozen, the wall-clock guard acts.
        mark = client.mark()
        client.clock_running = False
        client.request = None
        client.wait_seen(lambda s: s.envelope_state == StimulatorState.ENVELOPE_RAMPING_DOWN,
                         mark)
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 15.0)


@pytest.mark.graph
def test_example_config_starts(ros_env, tmp_path, rclpy_context) -> None:
    """config/stimulator/channels.yaml is a valid parameter file of the node."""
    config = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'stimulator'
    link = f'/tmp/fes_stim_config_{ros_env["ROS_DOMAIN_ID"]}'
    with NodeProcess('fes_stimulator', 'stimulator_emulator', ros_env,
                     ['--params-file', str(config / 'emulator.yaml'), '-p', f'link:={link}'],
                     str(tmp_path / 'emulator.log')):
        assert wait_for(lambda: pathlib.Path(link).exists(), graph_rig.TIMEOUT_S)
        with NodeProcess('fes_stimulator', 'stimulator', ros_env,
                         ['--params-file', str(config / 'channels.yaml'), '-p', f'port:={link}',
                          '-p', 'autostart:=true'], str(tmp_path / 'stimulator.log')):
            client = graph_rig.TestClient(rclpy_context)
            try:
                with graph_rig.SpinningExecutor(rclpy_context, [client]):
                    client.wait_state(
                        lambda s: s.device_state == StimulatorState.DEVICE_STIMULATING)
            finally:
                client.timer.cancel()
                client.destroy_node()
