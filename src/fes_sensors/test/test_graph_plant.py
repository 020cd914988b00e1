"""
The sensor chain with the real plant: plant, board emulator, pty, goniometer, against the truth.

The plant (fes_plant_sim, real time, sensor noise off so that quantisation is the only
measurement error) is driven by a quadriceps stimulation published here in place of the
stimulator, so the patient stands up and the knees move.
"""

import pathlib
import threading

from fes_common.qos import COMMAND_QOS, LATCHED_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import SensorHealth, SignalHealth, StimulationPulses
from fes_sensors.boards import BOARDS
from fes_sensors.graph_probes import Collector
from fes_sensors.velocity_filter import delay_samples, design_lowpass
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

CONFIG = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'sensors'
SPEC = BOARDS['goniometer']
TAPS = 7
# Quadriceps (channels 1 and 5) and gluteals (3 and 7) on, as a stand-up would start.
PULSE_WIDTH_US = [400.0, 0.0, 250.0, 0.0, 400.0, 0.0, 250.0, 0.0]
CURRENT_MA = [100.0, 0.0, 100.0, 0.0, 100.0, 0.0, 100.0, 0.0]

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def stimulation(node: Collector) -> StimulationPulses:
    """Return the stand-up stimulation, stamped now."""
    msg = StimulationPulses()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.pulse_width_us = PULSE_WIDTH_US
    msg.current_ma = CURRENT_MA
    msg.pulses_per_period = [1 if w > 0 else 0 for w in PULSE_WIDTH_US]
    msg.frequency_hz = [20.0] * 8
    return msg


def greedy_match(positions: np.ndarray, truth: np.ndarray, tolerance: float) -> list:
    """
    Pair each measured sample, in order, with the first later truth sample it equals.

    Equal = every angle within ``tolerance``; returns the truth index of each measured sample
    (None where no later truth sample matches).
    """
    matches, start = [], 0
    for row in positions:
        found = None
        for index in range(start, len(truth)):
            if np.all(np.abs(truth[index] - row) <= tolerance):
                found = index
                break
        matches.append(found)
        if found is not None:
            start = found + 1
    return matches


def stamp_ns(msg: object) -> int:
    """Return a message's header stamp in nanoseconds."""
    return msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec


def compare_with_truth(measured: list, truth: list, matches: list, label: str,
                       capsys: pytest.CaptureFixture) -> None:
    """
    Assert that paired joint_states equal the truth within quantisation and filter delay.

    ``matches[i]`` is the index in ``truth`` of measured sample i (None if unpaired). Angles:
    within half a count. Velocities: each angle within half a count makes each difference
    within one count per period, so the filtered velocity lies within sum|h| counts per period
    of the same filter applied to the true angles' differences.
    """
    assert list(truth[0].name) == list(measured[0].name)
    truth_positions = np.array([t.position for t in truth])
    truth_velocities = np.array([t.velocity for t in truth])
    knee = truth_positions[:, 1]
    assert np.ptp(knee) > 0.3, f'the knee hardly moved ({np.ptp(knee):.3f} rad)'
    matched = [i for i, m in enumerate(matches) if m is not None]
    assert len(matched) >= 0.75 * len(measured), f'{len(matched)} of {len(measured)} matched'
    positions = np.array([m.position for m in measured])
    paired = [matches[i] for i in matched]
    angle_error = np.max(np.abs(positions[matched] - truth_positions[paired]))
    assert angle_error <= SPEC.gain / 2.0 + 1e-9
    velocities = np.array([m.velocity for m in measured])
    stamps = np.array([stamp_ns(t) for t in truth])
    taps = design_lowpass(TAPS, 27.5, SPEC.rate_hz)
    noise_bound = np.sum(np.abs(taps)) * SPEC.gain * SPEC.rate_hz
    delay = delay_samples(TAPS)
    period_ns = 10 ** 9 / SPEC.rate_hz
    errors, lag_errors = [], []
    for i in matched:
        k = matches[i]
        if i < TAPS or k < TAPS:
            continue
        seen = matches[i - TAPS:i + 1]
        # The whole filter window reached the node and the probe: no lost frame or truth.
        if None in seen or np.any(np.diff(seen) != 1) or np.any(
                np.abs(np.diff(stamps[k - TAPS:k + 1]) - period_ns) > 1e5):
            continue
        differences = np.diff(truth_positions[k - TAPS:k + 1], axis=0) * SPEC.rate_hz
        expected = np.dot(taps[::-1], differences)      # taps[0] on the newest difference
        errors.append(np.abs(velocities[i] - expected))
        # For the report: against the true velocity one delay (3.5 samples) earlier.
        lo = k - int(np.ceil(delay))
        weight = np.ceil(delay) - delay
        delayed = (1 - weight) * truth_velocities[lo] + weight * truth_velocities[lo + 1]
        lag_errors.append(np.abs(velocities[i] - delayed))
    errors, lag_errors = np.array(errors), np.array(lag_errors)
    assert len(errors) >= 0.5 * len(measured)
    peak = np.max(np.abs(truth_velocities))
    with capsys.disabled():
        print(f'\n{label} -> goniometer: {len(matched)} of {len(measured)} samples equal the '
              f'truth within half a count (max {angle_error:.2e} rad); knee moved '
              f'{np.degrees(np.ptp(knee)):.1f} deg, peak {np.degrees(peak):.1f} deg/s; '
              f'velocity vs the filtered true angles: max error {np.max(errors):.4f} rad/s '
              f'over {len(errors)} samples (bound {noise_bound:.4f}); vs the true velocity '
              f'{delay * 10:.0f} ms earlier: rms {np.sqrt(np.mean(lag_errors ** 2)):.4f}, '
              f'max {np.max(lag_errors):.4f} rad/s')
    assert np.max(errors) <= noise_bound + 1e-9


def test_plant_board_emulator_pty_goniometer(
        rclpy_context: object,
        test_nodes: list,
        ros_env: dict,
        tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture) -> None:
    link = tmp_path / 'goniometer_board'
    plant = NodeProcess('fes_plant_sim', 'plant', ros_env, ros_args=[
        '-p', 'noise:=false', '-p', 'mode:=realtime'], log_path=str(tmp_path / 'plant.log'))
    emulator = NodeProcess('fes_sensors', 'board_emulator', ros_env, ros_args=[
        '-p', 'board:=goniometer', '-p', f'link:={link}'],
        log_path=str(tmp_path / 'emulator.log'))
    goniometer = NodeProcess('fes_sensors', 'goniometer', ros_env, ros_args=[
        '--params-file', str(CONFIG / 'goniometer.yaml'), '-p', 'source:=serial',
        '-p', f'port:={link}', '-p', 'reconnect.initial_s:=0.05'],
        log_path=str(tmp_path / 'goniometer.log'))
    with plant, emulator, goniometer:
        probe = Collector('probe', context=rclpy_context)
        test_nodes.append(probe)
        probe.collect(JointState, 'joint_states')
        probe.collect(JointState, 'plant/truth/joint_states')
        probe.collect(SensorHealth, 'sensors/health', LATCHED_QOS)
        stim_pub = probe.create_publisher(StimulationPulses, 'stim/delivered', COMMAND_QOS)
        with SpinningExecutor(rclpy_context, [probe]):
            assert wait_for(lambda: len(probe.of('joint_states')) > 20
                            and len(probe.of('plant/truth/joint_states')) > 20, 30.0)
            # One more second of measurement, so that what the serial path delivers from now
            # on (it lags by up to a second on this busy 2-core machine) was sampled after
            # the truth began arriving here.
            flowing = len(probe.of('joint_states'))
            assert wait_for(lambda: len(probe.of('joint_states')) > flowing + 100, 30.0)
            start_measured = len(probe.of('joint_states'))
            # Stimulate (repeated every 0.1 s, as the stimulator sends an update per
            # command) and record 3 s of the stand-up.
            probe.create_timer(0.1, lambda: stim_pub.publish(stimulation(probe)))
            assert wait_for(lambda: len(probe.of('joint_states')) - start_measured > 300,
                            30.0)
            measured = probe.of('joint_states')[start_measured:]
            truth = probe.of('plant/truth/joint_states')
            health = probe.last('sensors/health')
        assert goniometer.process.poll() is None
    positions = np.array([m.position for m in measured])
    truth_positions = np.array([t.position for t in truth])
    matches = greedy_match(positions, truth_positions, SPEC.gain / 2.0 + 1e-9)
    compare_with_truth(measured, truth, matches, 'plant (real time) -> pty', capsys)
    assert health.frames_corrupted == 0


def test_plant_in_lockstep_with_the_sim_source(
        rclpy_context: object,
        test_nodes: list,
        ros_env: dict,
        tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture) -> None:
    # The session's configuration: the plant owns /clock and integrates a period only when
    # stim/delivered (answered here for every /clock) arrives; the goniometer runs on sim time
    # and subscribes reliably; its stamps are the frames' sampling instants.
    plant = NodeProcess('fes_plant_sim', 'plant', ros_env, ros_args=[
        '-p', 'noise:=false', '-p', 'mode:=lockstep', '-p', 'lockstep.wait_timeout_s:=0.5'],
        log_path=str(tmp_path / 'plant.log'))
    goniometer = NodeProcess('fes_sensors', 'goniometer', ros_env, ros_args=[
        '--params-file', str(CONFIG / 'goniometer.yaml'), '-p', 'use_sim_time:=true',
        '-p', 'sim.reliable:=true'], log_path=str(tmp_path / 'goniometer.log'))
    with plant, goniometer:
        probe = Collector('probe', context=rclpy_context)
        test_nodes.append(probe)
        probe.collect(JointState, 'joint_states')
        probe.collect(JointState, 'plant/truth/joint_states')
        probe.collect(SensorHealth, 'sensors/health', LATCHED_QOS)
        stim_pub = probe.create_publisher(StimulationPulses, 'stim/delivered', COMMAND_QOS)
        clock = {'t': 0.0}
        ready = threading.Event()

        def answer(msg: Clock) -> None:
            if not ready.is_set():
                return      # the plant waits (or times out) until everyone has joined
            pulses = stimulation(probe)
            pulses.header.stamp = msg.clock
            clock['t'] = msg.clock.sec + msg.clock.nanosec * 1e-9
            stim_pub.publish(pulses)
        probe.create_subscription(Clock, '/clock', answer, 10)
        with SpinningExecutor(rclpy_context, [probe]):
            # Start the lockstep once the goniometer listens to the plant and we to both.
            # (Until then the plant steps on its wait timeout, so both streams trickle in.)
            assert wait_for(lambda: len(probe.of('joint_states')) >= 1
                            and len(probe.of('plant/truth/joint_states')) >= 1, 30.0)
            ready.set()
            assert wait_for(lambda: clock['t'] >= 3.0, 60.0)
            measured = probe.of('joint_states')
            truth = probe.of('plant/truth/joint_states')
            health = probe.last('sensors/health')
        assert goniometer.process.poll() is None
    # Pair by stamp: the goniometer keeps its frame's stamp, the plant stamps frame and truth
    # of one instant alike.
    assert len(measured) >= 250, f'only {len(measured)} joint_states in 3 s of sim time'
    index = {stamp_ns(t): k for k, t in enumerate(truth)}
    matches = [index.get(stamp_ns(m)) for m in measured]
    compare_with_truth(measured, truth, matches, 'plant (lockstep) -> sim source', capsys)
    assert health.frames_dropped == 0 and health.frames_corrupted == 0
    assert not any(s.flags & SignalHealth.FLAG_STALE for s in health.signals)
