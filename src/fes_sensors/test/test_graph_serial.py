"""
The sensor chain over the serial path: scripted plant, board emulator, pty, goniometer node.

The plant node (fes_plant_sim) was not in git when this was written; a scripted plant publishes
the AcquisitionFrames of a known trajectory with its ground truth instead.
"""

import pathlib
from typing import Callable

from fes_common.qos import LATCHED_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import SensorHealth, SignalHealth
from fes_sensors.boards import BOARDS
from fes_sensors.graph_probes import call, Collector, joint_trajectory, ScriptedPlant
from fes_sensors.graph_probes import set_parameters
from fes_sensors.sensor_node import OPEN_ERROR_LOG_PERIOD_S
from fes_sensors.velocity_filter import delay_samples, design_lowpass
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

CONFIG = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'sensors'
SPEC = BOARDS['goniometer']
TAPS = 7

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def test_a_wrong_port_is_an_error_line_at_once(ros_env: dict, tmp_path: pathlib.Path,
                                               capsys: pytest.CaptureFixture) -> None:
    """An ERROR naming the port within 1 s of the node's start, then on the retries, throttled."""
    log = tmp_path / 'goniometer.log'
    with NodeProcess('fes_sensors', 'goniometer', ros_env, ros_args=[
            '--params-file', str(CONFIG / 'goniometer.yaml'), '-p', 'source:=serial',
            '-p', f'port:={tmp_path / "no_such_board"}'], log_path=str(log)):
        assert wait_for(lambda: log.read_text().count('cannot open the board port') >= 2,
                        4 * OPEN_ERROR_LOG_PERIOD_S)
    lines = log.read_text().splitlines()
    errors = [line for line in lines if 'cannot open' in line]
    for line in errors:
        assert line.startswith('[ERROR]') and 'no_such_board' in line, line

    def stamp_s(line: str) -> float:
        return float(line.split('] [')[1].split(']')[0])
    # From the node's first log line (the process is up) to the error, by the log's own stamps.
    first_s = min(stamp_s(line) for line in lines if line.startswith('['))
    assert stamp_s(errors[0]) - first_s < 1.0, lines[:5]
    gaps = [stamp_s(b) - stamp_s(a) for a, b in zip(errors, errors[1:])]
    assert all(gap > 0.9 * OPEN_ERROR_LOG_PERIOD_S for gap in gaps), gaps
    with capsys.disabled():
        print(f"\nwrong port: error line {stamp_s(errors[0]) - first_s:.3f} s after the node's "
              f'first log line, then every {", ".join(f"{gap:.2f}" for gap in gaps)} s: '
              f'{errors[0][:120]}')


def start_pair(ros_env: dict, tmp_path: pathlib.Path, emulator_args: list = ()) -> tuple:
    link = tmp_path / 'goniometer_board'
    emulator = NodeProcess('fes_sensors', 'board_emulator', ros_env, ros_args=[
        # Reliable from the scripted plant: frame losses are then only the injected ones.
        '-p', 'board:=goniometer', '-p', f'link:={link}', '-p', 'sim.reliable:=true',
        *emulator_args],
        log_path=str(tmp_path / 'emulator.log'))
    goniometer = NodeProcess('fes_sensors', 'goniometer', ros_env, ros_args=[
        '--params-file', str(CONFIG / 'goniometer.yaml'), '-p', 'source:=serial',
        '-p', f'port:={link}', '-p', 'reconnect.initial_s:=0.05', '-p', 'reconnect.max_s:=0.2',
        '-p', 'health.corruption_window_s:=0.3', '-p', 'health.period_s:=0.1'],
        log_path=str(tmp_path / 'goniometer.log'))
    return emulator, goniometer


def scripted_plant_and_probe(context: object, test_nodes: list) -> tuple:
    """Return a scripted goniometer plant and a probe of joint_states and sensors/health."""
    plant = ScriptedPlant(context=context)
    probe = Collector('probe', context=context)
    test_nodes.extend([plant, probe])
    probe.collect(JointState, 'joint_states')
    probe.collect(SensorHealth, 'sensors/health', LATCHED_QOS)
    return plant, probe


def combined_flags(msg: SensorHealth) -> int:
    flags = 0
    for signal in msg.signals:
        flags |= signal.flags
    return flags


def test_serial_joint_states_equal_the_ground_truth(
        rclpy_context: object,
        test_nodes: list,
        ros_env: dict,
        tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture) -> None:
    emulator, goniometer = start_pair(ros_env, tmp_path)
    with emulator, goniometer:
        plant, probe = scripted_plant_and_probe(rclpy_context, test_nodes)
        with SpinningExecutor(rclpy_context, [plant, probe]):
            # Connected and receiving: the health turns clean once frames flow.
            assert wait_for(lambda: probe.last('sensors/health') is not None
                            and combined_flags(probe.last('sensors/health')) == 0, 20.0)
            # The scripted plant's 100 Hz timer runs in this test process and slows down when the
            # machine is busy: wait for the samples, however long they take to come.
            assert wait_for(lambda: len(probe.of('joint_states')) >= 250, 90.0), \
                f"{len(probe.of('joint_states'))} joint_states, {len(plant.truth)} frames sent"
            with plant.lock:
                plant.paused = True
                truth = list(plant.truth)
            measured = probe.of('joint_states')
        health = probe.last('sensors/health')
        assert goniometer.process.poll() is None and emulator.process.poll() is None
    assert list(measured[0].name) == ['hip_left', 'knee_left', 'ankle_left', 'hip_right',
                                      'knee_right', 'ankle_right']
    truth_positions = np.array([t['position'] for t in truth])
    truth_k = np.array([t['k'] for t in truth])
    positions = np.array([m.position for m in measured])
    # Pair each published sample with the ground-truth sample it came from: the one whose six
    # angles all match within half a count (every sample of the trajectory is distinct).
    distance = np.max(np.abs(positions[:, None, :] - truth_positions[None, :, :]), axis=2)
    match = np.argmin(distance, axis=1)
    half_count = SPEC.gain / 2.0
    assert np.all(distance[np.arange(len(match)), match] <= half_count + 1e-9)
    assert np.all(np.diff(match) > 0)                    # in order, none repeated
    assert len(match) >= 0.75 * (match[-1] - match[0] + 1)  # best effort: few lost on loopback
    # Velocities: the true velocity one filter delay earlier, within the quantisation noise
    # through the filter (each difference is off by at most one count per period).
    taps = design_lowpass(TAPS, 27.5, SPEC.rate_hz)
    noise_bound = np.sum(np.abs(taps)) * SPEC.gain * SPEC.rate_hz
    delay_s = delay_samples(TAPS) / SPEC.rate_hz
    velocities = np.array([m.velocity for m in measured])
    # Check the samples whose whole filter window arrived without a gap (a frame lost on its
    # way to the node is also missing here, so consecutive here means consecutive there).
    k_seen = truth_k[match]
    window = TAPS + 1
    checkable = np.array([i >= window and np.all(np.diff(k_seen[i - window:i + 1]) == 1)
                          for i in range(len(k_seen))])
    assert np.count_nonzero(checkable) >= 0.5 * len(k_seen)
    expected = np.array([joint_trajectory(k / SPEC.rate_hz - delay_s)['velocity']
                         for k in k_seen])
    error = np.abs(velocities[checkable] - expected[checkable])
    # 2e-3 rad/s: the residual of the delay approximation on these sinusoids (<= 0.9 Hz).
    with capsys.disabled():
        print(f'\nserial end to end: {len(match)} of {match[-1] - match[0] + 1} samples '
              f'({np.count_nonzero(checkable)} with a full filter window), '
              f'angle error max {np.max(distance[np.arange(len(match)), match]):.2e} rad '
              f'(half count {half_count:.2e}), velocity error after the {delay_s * 1e3:.0f} ms '
              f'delay max {np.max(error):.2e} rad/s (bound {noise_bound + 2e-3:.2e})')
    assert np.max(error) <= noise_bound + 2e-3
    assert health.frames_corrupted == 0 and health.disconnects == 0


def test_serial_faults_end_in_the_right_flags_and_no_crash(
        rclpy_context: object,
        test_nodes: list,
        ros_env: dict,
        tmp_path: pathlib.Path) -> None:
    emulator, goniometer = start_pair(ros_env, tmp_path, ['-p', 'unplug_duration_s:=1.0'])
    with emulator, goniometer:
        plant, probe = scripted_plant_and_probe(rclpy_context, test_nodes)

        def health() -> SensorHealth:
            return probe.last('sensors/health')

        def clean() -> bool:
            return health() is not None and combined_flags(health()) == 0

        with SpinningExecutor(rclpy_context, [plant, probe]):
            assert wait_for(clean, 20.0)

            def inject(fault: str, every: int, until: Callable[[], bool]) -> None:
                """Inject a fault into every n-th frame until ``until``, then stop it."""
                set_parameters(probe, '/board_emulator', {fault: every})
                assert wait_for(until, 10.0), fault
                set_parameters(probe, '/board_emulator', {fault: 0})
                assert wait_for(clean, 10.0), fault

            # Corrupted frames: every 10th frame fails its checksum; each is also missing
            # from the sequence.
            inject('fault.corrupt_every_n', 10, lambda: health().frames_corrupted >= 3)
            assert any(combined_flags(m) == SignalHealth.FLAG_CORRUPTED
                       for m in probe.of('sensors/health'))
            assert health().frames_dropped >= health().frames_corrupted - 1

            # Noise bytes before every 2nd frame: counted as corruption, the frames kept. (On
            # this busy machine a few frames may be lost anyway, so: far fewer than the noise.)
            dropped, corrupted = health().frames_dropped, health().frames_corrupted
            inject('fault.garbage_every_n', 2,
                   lambda: health().frames_corrupted >= corrupted + 20)
            assert health().frames_dropped - dropped < (health().frames_corrupted - corrupted) / 4
            dropped, corrupted = health().frames_dropped, health().frames_corrupted

            # Every 2nd frame skipped by the board: dropped (sequence gaps), not corrupted.
            inject('fault.drop_every_n', 2, lambda: health().frames_dropped >= dropped + 20)
            assert health().frames_corrupted - corrupted < (health().frames_dropped - dropped) / 4

            # Unplugged, then plugged back after 1 s on a new pty.
            response = call(probe, Trigger, '/board_emulator/unplug', Trigger.Request())
            assert response.success
            assert wait_for(lambda: combined_flags(health()) & SignalHealth.FLAG_DISCONNECTED
                            and health().disconnects == 1, 10.0)
            disconnected = health()
            assert all(s.flags & SignalHealth.FLAG_DISCONNECTED for s in disconnected.signals)
            assert wait_for(lambda: combined_flags(health()) & SignalHealth.FLAG_STALE, 10.0)
            received = len(probe.of('joint_states'))
            assert wait_for(clean, 20.0)
            assert wait_for(lambda: len(probe.of('joint_states')) > received + 50, 10.0)
            assert health().disconnects == 1
        assert goniometer.process.poll() is None, 'the goniometer node died'
        assert emulator.process.poll() is None
        assert goniometer.stop() == 0
