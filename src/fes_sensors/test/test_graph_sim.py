"""
The sensor nodes on the plant's raw frames (``source: sim``): ground truth, health, zeroing.

A scripted plant publishes AcquisitionFrames from known counts; expected values are computed
here from the contract's calibration (docs/contracts.md), independently of the nodes' code.
"""

import math
import pathlib

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from fes_common.qos import LATCHED_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import Insoles, SensorHealth, SignalHealth
from fes_sensors.graph_probes import call, Collector, ScriptedPlant
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

CONFIG = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'sensors'
TWO_PI = 2.0 * math.pi

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def angle_counts(angles_rad: list) -> list:
    """Return the counts of angles by the contract: 0..65535 over -pi..+pi."""
    return [int(round((a + math.pi) * 65535 / TWO_PI)) for a in angles_rad]


def flags_of(msg: SensorHealth) -> dict:
    return {s.name: s.flags for s in msg.signals}


def test_goniometer_on_the_plant_topic(
        rclpy_context: object,
        test_nodes: list,
        ros_env: dict,
        tmp_path: pathlib.Path) -> None:
    standing = [0.02, 0.05, -0.03, 0.01, 0.04, 0.02]
    posture = {'angles': standing, 'knee_left': None}

    def counts_of(k: int, t_s: float) -> list:
        angles = list(posture['angles'])
        if posture['knee_left'] is not None:
            angles[1] = posture['knee_left']
        return angle_counts(angles)

    node = NodeProcess('fes_sensors', 'goniometer', ros_env, ros_args=[
        '--params-file', str(CONFIG / 'goniometer.yaml'), '-p', 'health.period_s:=0.1',
        # 0.5 s rather than 0.1 s: this shared 2-core machine can stall the scripted plant.
        '-p', 'health.corruption_window_s:=0.3', '-p', 'health.stale_timeout_s:=0.5'],
        log_path=str(tmp_path / 'goniometer.log'))
    with node:
        plant = ScriptedPlant('goniometer', counts_of, context=rclpy_context)
        probe = Collector('probe', context=rclpy_context)
        test_nodes.extend([plant, probe])
        probe.collect(JointState, 'joint_states')
        probe.collect(SensorHealth, 'sensors/health', LATCHED_QOS)
        probe.collect(DiagnosticArray, '/diagnostics', 10)

        def health() -> SensorHealth:
            return probe.last('sensors/health')

        def all_flags() -> set:
            return set(flags_of(health()).values()) if health() else {None}

        # The plant spins alone so that it can stop before it vanishes (see vanish()).
        plant_spin = SpinningExecutor(rclpy_context, [plant])
        with SpinningExecutor(rclpy_context, [probe]), plant_spin:
            assert wait_for(lambda: all_flags() == {0} and len(probe.of('joint_states')) > 3,
                            20.0)
            # Angles: exactly the calibration of the counts sent; stamp = the frame's.
            message = probe.last('joint_states')
            with plant.lock:
                stamps = {(t['stamp'].sec, t['stamp'].nanosec) for t in plant.truth}
            assert (message.header.stamp.sec, message.header.stamp.nanosec) in stamps
            expected = [-math.pi + c * TWO_PI / 65535 for c in angle_counts(standing)]
            np.testing.assert_allclose(message.position, expected, atol=1e-12)
            np.testing.assert_allclose(message.velocity, 0.0, atol=1e-9)

            # Out of range: the left knee at 3 rad, beyond its 2.62 rad (150 deg) limit.
            posture['knee_left'] = 3.0
            assert wait_for(lambda: flags_of(health()).get('knee_left')
                            == SignalHealth.FLAG_OUT_OF_RANGE, 10.0)
            assert {f for n, f in flags_of(health()).items() if n != 'knee_left'} == {0}
            assert health().out_of_range_samples > 0
            posture['knee_left'] = None
            assert wait_for(lambda: all_flags() == {0}, 10.0)

            # Dropped frames: 1000 sequence numbers skipped (more than best-effort losses on
            # this busy machine could add up to).
            dropped = health().frames_dropped
            with plant.lock:
                plant.skip = 1000
            assert wait_for(lambda: health().frames_dropped >= dropped + 1000, 10.0)
            assert health().frames_dropped < dropped + 1100
            assert any(set(flags_of(m).values()) == {SignalHealth.FLAG_CORRUPTED}
                       for m in probe.of('sensors/health'))
            assert wait_for(lambda: all_flags() == {0}, 10.0)

            # Stale: the plant stops publishing; the diagnostics say ERROR.
            with plant.lock:
                plant.paused = True
            assert wait_for(lambda: all_flags() == {SignalHealth.FLAG_STALE}, 10.0)
            assert wait_for(lambda: probe.last('/diagnostics').status[0].level
                            == DiagnosticStatus.ERROR, 10.0)
            with plant.lock:
                plant.paused = False
            assert wait_for(lambda: all_flags() == {0}, 10.0)

            # Zeroing: refused when seated (knee 1.2 rad), accepted when standing.
            posture['knee_left'] = 1.2
            assert wait_for(lambda: abs(probe.last('joint_states').position[1] - 1.2) < 1e-3,
                            10.0)
            refused = call(probe, Trigger, '/goniometer/zero', Trigger.Request())
            assert not refused.success and 'channel 1' in refused.message
            posture['knee_left'] = None
            assert wait_for(lambda: abs(probe.last('joint_states').position[1]
                                        - expected[1]) < 1e-9, 10.0)
            accepted = call(probe, Trigger, '/goniometer/zero', Trigger.Request())
            assert accepted.success, accepted.message
            assert wait_for(lambda: np.allclose(probe.last('joint_states').position, 0.0,
                                                atol=1e-12), 10.0)
            # A later flexion reads relative to the new reference.
            posture['angles'] = [a + 0.5 for a in standing]
            shifted = [-math.pi + c * TWO_PI / 65535 - e
                       for c, e in zip(angle_counts(posture['angles']), expected)]
            assert wait_for(lambda: np.allclose(probe.last('joint_states').position, shifted,
                                                atol=1e-12), 10.0)

            # The plant goes away: disconnected.
            plant_spin.stop()
            plant.vanish()
            assert wait_for(lambda: all(f & SignalHealth.FLAG_DISCONNECTED
                                        for f in flags_of(health()).values()), 10.0)
        assert node.process.poll() is None
        assert node.stop() == 0


def test_health_runs_on_wall_time_when_sim_time_stops(
        rclpy_context: object,
        test_nodes: list,
        ros_env: dict,
        tmp_path: pathlib.Path) -> None:
    # use_sim_time with no /clock at all: the node clock stands still, as when a lockstep plant
    # dies. The health check must still run and report the plant gone.
    node = NodeProcess('fes_sensors', 'goniometer', ros_env, ros_args=[
        '--params-file', str(CONFIG / 'goniometer.yaml'), '-p', 'use_sim_time:=true',
        '-p', 'health.period_s:=0.1'], log_path=str(tmp_path / 'goniometer.log'))
    with node:
        plant = ScriptedPlant('goniometer', lambda k, t: angle_counts([0.1] * 6),
                              context=rclpy_context)
        probe = Collector('probe', context=rclpy_context)
        test_nodes.extend([plant, probe])
        probe.collect(SensorHealth, 'sensors/health', LATCHED_QOS)
        probe.collect(JointState, 'joint_states')
        plant_spin = SpinningExecutor(rclpy_context, [plant])
        with SpinningExecutor(rclpy_context, [probe]), plant_spin:
            assert wait_for(lambda: len(probe.of('joint_states')) > 5, 20.0)
            assert wait_for(lambda: probe.last('sensors/health') is not None and not any(
                s.flags & SignalHealth.FLAG_DISCONNECTED
                for s in probe.last('sensors/health').signals), 10.0)
            plant_spin.stop()
            plant.vanish()
            assert wait_for(lambda: all(
                s.flags & SignalHealth.FLAG_DISCONNECTED
                for s in probe.last('sensors/health').signals), 10.0)
            stamp = probe.last('sensors/health').header.stamp
            assert (stamp.sec, stamp.nanosec) == (0, 0)     # the node clock never moved
        assert node.stop() == 0


def test_insole_gyro_and_handle_nodes(
        rclpy_context: object,
        test_nodes: list,
        ros_env: dict,
        tmp_path: pathlib.Path) -> None:
    insole_counts = [2000, 1000, 500, 0, 40, 4]          # right foot nearly unloaded
    gyro_counts = [(-1) ** k * 100 * k for k in range(21)]
    handle_counts = [2048, 3000, 1000, 0, 4095, 2047]    # right fx, fy saturated
    nodes = [NodeProcess('fes_sensors', name, ros_env, ros_args=[
        '--params-file', str(CONFIG / f'{name}.yaml'), '-p', 'health.period_s:=0.1',
        # Three scripted plants share this process on 2 busy cores: allow them stalls.
        '-p', 'health.stale_timeout_s:=1.0'],
        log_path=str(tmp_path / f'{name}.log')) for name in ('insole', 'gyro', 'handle')]
    with nodes[0], nodes[1], nodes[2]:
        plants = [ScriptedPlant('insole', lambda k, t: insole_counts, context=rclpy_context),
                  ScriptedPlant('gyro', lambda k, t: gyro_counts, context=rclpy_context),
                  ScriptedPlant('handle', lambda k, t: handle_counts, context=rclpy_context)]
        probe = Collector('probe', context=rclpy_context)
        test_nodes.extend(plants + [probe])
        probe.collect(Insoles, 'insoles')
        probe.collect(Imu, 'imu/thigh_left')
        probe.collect(Imu, 'imu/foot_right')
        probe.collect(WrenchStamped, 'handles/left')
        probe.collect(WrenchStamped, 'handles/right')
        probe.collect(SensorHealth, 'sensors/health', LATCHED_QOS)
        topics = ['insoles', 'imu/thigh_left', 'imu/foot_right', 'handles/left', 'handles/right']

        def health_of(sensor: str) -> SensorHealth:
            found = [m for m in probe.of('sensors/health') if m.sensor == sensor]
            return found[-1] if found else None

        with SpinningExecutor(rclpy_context, plants + [probe]):
            assert wait_for(lambda: all(probe.last(t) is not None for t in topics)
                            and all(health_of(s) is not None
                                    for s in ('insole', 'gyro', 'handle')), 20.0)
            saturated = SignalHealth.FLAG_OUT_OF_RANGE
            handle_flags = {'left_fx': 0, 'left_fy': 0, 'left_fz': 0, 'right_fx': saturated,
                            'right_fy': saturated, 'right_fz': 0}
            assert wait_for(lambda: flags_of(health_of('handle')) == handle_flags, 10.0)
            assert wait_for(lambda: set(flags_of(health_of('gyro')).values()) == {0}, 10.0)
            assert wait_for(lambda: set(flags_of(health_of('insole')).values()) == {0}, 10.0)
            assert len(health_of('gyro').signals) == 21
            insoles = probe.last('insoles')
    # Insoles: N = counts * 1000 / 4095; CoP by hand from the contract's cell positions.
    forces = [c * 1000 / 4095 for c in insole_counts]
    total_left = sum(forces[:3])
    assert insoles.left.side == 'left' and insoles.header.frame_id == 'foot'
    assert insoles.left.force_n == pytest.approx(total_left)
    assert insoles.left.cop_x_m == pytest.approx(
        (forces[0] * 0.02 + forces[1] * 0.17 + forces[2] * 0.16) / total_left)
    assert insoles.left.cop_y_m == pytest.approx(
        (forces[1] * 0.03 - forces[2] * 0.03) / total_left)
    np.testing.assert_allclose(insoles.left.cell_forces_n, forces[:3])
    assert insoles.right.force_n == pytest.approx(sum(forces[3:]))   # 10.7 N < 20 N
    assert math.isnan(insoles.right.cop_x_m) and math.isnan(insoles.right.cop_y_m)
    # Gyroscopes: rad/s = counts * (2000 / 32767) * pi / 180, segment-major x, y, z.
    gain = 2000 / 32767 * math.pi / 180
    thigh_left = probe.last('imu/thigh_left')
    assert thigh_left.header.frame_id == 'thigh_left'
    assert [thigh_left.angular_velocity.x, thigh_left.angular_velocity.y,
            thigh_left.angular_velocity.z] == pytest.approx([c * gain for c in gyro_counts[3:6]])
    foot_right = probe.last('imu/foot_right')
    assert foot_right.angular_velocity.z == pytest.approx(gyro_counts[20] * gain)
    assert foot_right.orientation_covariance[0] == -1.0
    # Handles: N = counts * 2000 / 4095 - 1000; the saturated right channels are out of range.
    left = probe.last('handles/left')
    assert [left.wrench.force.x, left.wrench.force.y, left.wrench.force.z] == pytest.approx(
        [c * 2000 / 4095 - 1000 for c in handle_counts[:3]])
    assert math.isnan(left.wrench.torque.x)
    assert probe.last('handles/right').header.frame_id == 'handle_right'


@pytest.mark.parametrize('override, name', [
    ('calibration.gain:=[1.0, 2.0]', 'calibration.gain'),
    ('source:=usb', 'source'),
    ('calibration.sign:=[1.0, 1.0, 0.5, 1.0, 1.0, 1.0]', 'calibration.sign'),
    ('velocity_filter.cutoff_hz:=40.0', 'velocity_filter.cutoff_hz'),
])
def test_bad_parameters_fail_at_start_naming_the_parameter(
        ros_env: dict,
        tmp_path: pathlib.Path,
        override: str,
        name: str) -> None:
    log = tmp_path / 'goniometer.log'
    node = NodeProcess('fes_sensors', 'goniometer', ros_env, ros_args=[
        '--params-file', str(CONFIG / 'goniometer.yaml'), '-p', override], log_path=str(log))
    with node:
        assert wait_for(lambda: node.process.poll() is not None, 20.0)
        assert node.process.returncode != 0
    assert name in log.read_text()
