"""The plant executable: lockstep on /clock, raw frames that decode to the truth, stimulation."""

import threading
from typing import Dict, Iterator, List, Tuple

from fes_common.qos import SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import AcquisitionFrame, StimulationPulses
from fes_plant_sim import sensors
import numpy as np
import pytest
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

TIMEOUT_S = 20.0
QUAD_ON = [400.0, 0.0, 0.0, 0.0, 400.0, 0.0, 0.0, 0.0]


class Stimulator(Node):
    """Stands in for the emulated stimulator: answers every /clock with stim/delivered."""

    def __init__(self, context: Context) -> None:
        super().__init__('fake_emulator', context=context)
        self.lock = threading.Lock()
        self.clocks: List[float] = []
        self.frames: Dict[str, List[Tuple[float, List[int]]]] = {b: [] for b in sensors.BOARDS}
        self.truth: List[Tuple[float, List[float]]] = []
        self.pulse_width = [0.0] * 8
        self.answer = True
        self.nan_next = False
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.create_publisher(StimulationPulses, 'stim/delivered', reliable)
        self.create_subscription(Clock, '/clock', self._on_clock, 10)
        for board in sensors.BOARDS:
            self.create_subscription(AcquisitionFrame, f'plant/raw/{board}',
                                     lambda m, b=board: self._on_frame(b, m), reliable)
        self.create_subscription(JointState, 'plant/truth/joint_states', self._on_truth,
                                 SENSOR_QOS)

    @staticmethod
    def _seconds(stamp) -> float:
        return Time.from_msg(stamp).nanoseconds * 1e-9

    def _on_frame(self, board: str, msg: AcquisitionFrame) -> None:
        with self.lock:
            self.frames[board].append((self._seconds(msg.header.stamp), list(msg.counts)))

    def _on_truth(self, msg: JointState) -> None:
        with self.lock:
            self.truth.append((self._seconds(msg.header.stamp), list(msg.position)))

    def _on_clock(self, msg: Clock) -> None:
        with self.lock:
            self.clocks.append(self._seconds(msg.clock))
        if not self.answer:
            return
        pulses = StimulationPulses()
        pulses.header.stamp = msg.clock
        pulses.pulse_width_us = [float('nan')] * 8 if self.nan_next else self.pulse_width
        self.nan_next = False
        pulses.current_ma = [110.0] * 8
        pulses.pulses_per_period = [1] * 8
        pulses.frequency_hz = [25.0] * 8
        self.pub.publish(pulses)

    def sim_time(self) -> float:
        with self.lock:
            return self.clocks[-1] if self.clocks else -1.0

    def knee_at(self, t: float) -> float:
        with self.lock:
            return next(p[1] for s, p in reversed(self.truth) if s <= t + 1e-6)


@pytest.fixture
def lockstep(rclpy_context: Context, ros_env: Dict[str, str], tmp_path) -> Iterator[Stimulator]:
    """Start the plant in lockstep, standing, with a long wait timeout, and the fake stimulator."""
    probe = Stimulator(rclpy_context)
    params = ['-p', 'mode:=lockstep', '-p', 'lockstep.wait_timeout_s:=5.0',
              '-p', 'initial_posture:=standing', '-p', 'seed:=3']
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_plant_sim', 'plant', ros_env, params, str(tmp_path / 'plant.log')):
        yield probe
    probe.destroy_node()


def test_lockstep_frames_clock_and_stimulation(lockstep: Stimulator, tmp_path) -> None:
    probe = lockstep
    # The first /clock may go out before discovery; the 5 s wait timeout then restarts the loop.
    probe.pulse_width = QUAD_ON
    assert wait_for(lambda: probe.sim_time() >= 0.5, TIMEOUT_S)
    with probe.lock:
        clocks = list(probe.clocks)
    # Each period is integrated only after our answer: the clock steps by exactly one period
    # (a clock may be repeated while the plant waits: same time, no step).
    steps = np.diff(clocks)
    assert np.all((np.abs(steps) < 1e-9) | (np.abs(steps - 0.01) < 1e-6)), steps
    assert np.sum(steps > 0) >= 49
    # Raw frames: goniometer at 100 Hz, gyro at 200 Hz, stamped at the sampling instants.
    with probe.lock:
        gon = list(probe.frames['goniometer'])
        gyro = list(probe.frames['gyro'])
        truth = list(probe.truth)
    # Sampling instants: 10 ms apart for the goniometer, 5 ms for the gyro.
    gon_stamps = np.array(sorted({s for s, _ in gon}))
    gyro_stamps = np.array(sorted({s for s, _ in gyro}))
    assert np.allclose(np.diff(gon_stamps[-30:]), 0.01, atol=1e-6)
    assert np.allclose(np.diff(gyro_stamps[-60:]), 0.005, atol=1e-6)
    assert len(gon[-1][1]) == 6 and len(gyro[-1][1]) == 21
    # Counts decode to the truth within noise (0.1 deg sd) and quantisation (one count).
    truth_by_stamp = {round(s, 6): p for s, p in truth}
    board = sensors.BOARDS['goniometer']
    matched = 0
    for stamp, counts in gon:
        if round(stamp, 6) in truth_by_stamp:
            decoded = sensors.decode(board, counts)
            assert np.allclose(decoded, truth_by_stamp[round(stamp, 6)],
                               atol=6 * board.noise_sd + board.gain)
            matched += 1
    assert matched >= 20
    # With the quadriceps on, standing holds: the knee stays nearly straight.
    held = probe.sim_time()
    assert probe.knee_at(held) < 0.2
    # A malformed (NaN) message is ignored: the plant keeps the last pulses and keeps stepping.
    probe.nan_next = True
    assert wait_for(lambda: probe.sim_time() >= held + 0.3, TIMEOUT_S)
    assert probe.knee_at(probe.sim_time()) < 0.2
    # Stimulation off: the knees buckle (once they have crept off the hyperextension stop,
    # where the weight in front of them locks them, in about a second).
    probe.pulse_width = [0.0] * 8
    off = probe.sim_time()
    assert wait_for(lambda: probe.sim_time() >= off + 1.5, TIMEOUT_S)
    assert probe.knee_at(probe.sim_time()) > 0.6
    assert 'malformed message ignored' in (tmp_path / 'plant.log').read_text()


def test_bad_profile_fails_at_start_with_the_parameter_name(ros_env: Dict[str, str],
                                                            tmp_path) -> None:
    log = tmp_path / 'bad.log'
    process = NodeProcess('fes_plant_sim', 'plant', ros_env, ['-p', 'profile:=no_such_patient'],
                          str(log))
    try:
        process.process.wait(timeout=TIMEOUT_S)
    finally:
        code = process.stop()
    assert code != 0
    assert "parameter 'profile'" in log.read_text()


def test_realtime_mode_streams_frames_with_consecutive_sequences(rclpy_context: Context,
                                                                 ros_env: Dict[str, str],
                                                                 tmp_path) -> None:
    probe = Node('realtime_probe', context=rclpy_context)
    frames: List[AcquisitionFrame] = []
    lock = threading.Lock()

    def on_frame(msg: AcquisitionFrame) -> None:
        with lock:
            frames.append(msg)

    probe.create_subscription(AcquisitionFrame, 'plant/raw/handle', on_frame, SENSOR_QOS)
    log = tmp_path / 'plant.log'
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_plant_sim', 'plant', ros_env, ['-p', 'mode:=realtime'],
                        str(log)) as plant:
        assert wait_for(lambda: len(frames) >= 30, TIMEOUT_S)
        # Its executor (rclpy's EventsExecutor) stops on SIGTERM as the others do: status 0.
        assert plant.stop() == 0, log.read_text()
    probe.destroy_node()
    with lock:
        got = list(frames)
    sequences = [f.sequence for f in got]
    stamps = [Stimulator._seconds(f.header.stamp) for f in got]
    # Best-effort transport may drop a frame; the counter and stamps show the gap exactly.
    gaps = np.diff(sequences)
    assert np.all(gaps >= 1) and np.mean(gaps == 1) > 0.8
    assert np.allclose(np.diff(stamps), 0.01 * gaps, atol=1e-6)
    assert all(f.board == 'handle' and len(f.counts) == 6 for f in got)


def test_lockstep_without_pulses_steps_on_timeout_and_says_so(rclpy_context: Context,
                                                              ros_env: Dict[str, str],
                                                              tmp_path) -> None:
    probe = Node('clock_probe', context=rclpy_context)
    clocks: List[float] = []
    probe.create_subscription(Clock, '/clock',
                              lambda m: clocks.append(Stimulator._seconds(m.clock)), 10)
    log = tmp_path / 'plant.log'
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_plant_sim', 'plant', ros_env,
                        ['-p', 'mode:=lockstep', '-p', 'lockstep.wait_timeout_s:=0.05'],
                        str(log)) as plant:
        # Nobody answers: each period is integrated after the 50 ms timeout, with no pulses.
        assert wait_for(lambda: bool(clocks) and max(clocks) >= 0.1, TIMEOUT_S)
        assert plant.stop() == 0, log.read_text()
    probe.destroy_node()
    assert 'lockstep: no stim/delivered' in log.read_text()


def test_bad_channel_map_fails_at_start_with_the_parameter_name(ros_env: Dict[str, str],
                                                                tmp_path) -> None:
    log = tmp_path / 'bad.log'
    channels = '[quadriceps_left, none, none, none, soleus_right, none, none, none]'
    process = NodeProcess('fes_plant_sim', 'plant', ros_env,
                          ['-p', f'channel_muscles:={channels}'], str(log))
    try:
        process.process.wait(timeout=TIMEOUT_S)
    finally:
        code = process.stop()
    assert code != 0
    text = log.read_text()
    assert "parameter 'channel_muscles'" in text and 'soleus_right' in text


class AnsweringStimulator(Node):
    """Stands in for the stimulator and its device: announces answers, publishes deliveries."""

    def __init__(self, context: Context) -> None:
        super().__init__('fake_stimulator', context=context)
        self.lock = threading.Lock()
        self.clocks: List[float] = []
        reliable = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        self.delivered = self.create_publisher(StimulationPulses, 'stim/delivered', reliable)
        self.answers = self.create_publisher(StimulationPulses, 'stim/answer', reliable)
        self.create_subscription(Clock, '/clock', self._on_clock, 10)

    def _on_clock(self, msg: Clock) -> None:
        with self.lock:
            self.clocks.append(Stimulator._seconds(msg.clock))

    def sim_time(self) -> float:
        with self.lock:
            return max(self.clocks, default=-1.0)

    @staticmethod
    def pulses(width: float, stamp_s: float) -> StimulationPulses:
        msg = StimulationPulses()
        msg.header.stamp = Time(nanoseconds=int(round(stamp_s * 1e9))).to_msg()
        msg.pulse_width_us = [width, 0.0, 0.0, 0.0, width, 0.0, 0.0, 0.0]
        msg.current_ma = [100.0 if width else 0.0, 0.0, 0.0, 0.0, 100.0 if width else 0.0,
                          0.0, 0.0, 0.0]
        msg.pulses_per_period = [1 if width else 0, 0, 0, 0, 1 if width else 0, 0, 0, 0]
        msg.frequency_hz = [20.0 if width else 0.0, 0.0, 0.0, 0.0, 20.0 if width else 0.0,
                            0.0, 0.0, 0.0]
        return msg

    def deliver(self, width: float, stamp_s: float) -> None:
        self.delivered.publish(self.pulses(width, stamp_s))

    def answer(self, width: float, stamp_s: float) -> None:
        self.answers.publish(self.pulses(width, stamp_s))


def test_lockstep_integrates_each_period_with_the_delivery_of_its_answer(
        rclpy_context: Context, ros_env: Dict[str, str], tmp_path) -> None:
    probe = AnsweringStimulator(rclpy_context)
    params = ['-p', 'mode:=lockstep', '-p', 'lockstep.wait_timeout_s:=5.0']
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_plant_sim', 'plant', ros_env, params, str(tmp_path / 'plant.log')):
        assert wait_for(lambda: probe.delivered.get_subscription_count() >= 1 and
                        probe.answers.get_subscription_count() >= 1, TIMEOUT_S)
        # Wait out a period that began before we were heard (the 5 s timeout ends it).
        assert wait_for(lambda: probe.sim_time() >= 0.0, TIMEOUT_S)
        start = probe.sim_time()
        # Once answers are announced, a period ends on the delivery of its answer...
        probe.answer(100.0, start)
        probe.deliver(100.0, start)
        assert wait_for(lambda: probe.sim_time() >= start + 0.01 - 1e-9, 2.0)
        t = start + 0.01
        # ... and on no other delivery stamped in it: a keep-alive (the output before) or a
        # write on the device I/O's own clock leaves the period waiting.
        probe.answer(200.0, t)
        probe.deliver(100.0, t)
        probe.deliver(150.0, t)
        assert not wait_for(lambda: probe.sim_time() > t + 1e-9, 0.5)
        # The answer's delivery ends it, whatever the device's stamp (its clock may lag).
        probe.deliver(200.0, t - 0.01)
        assert wait_for(lambda: probe.sim_time() >= t + 0.01 - 1e-9, 2.0)
        t += 0.01
        # Delivered before its answer is announced: the period ends on the announcement.
        probe.deliver(120.0, t)
        assert not wait_for(lambda: probe.sim_time() > t + 1e-9, 0.3)
        probe.answer(120.0, t)
        assert wait_for(lambda: probe.sim_time() >= t + 0.01 - 1e-9, 2.0)
        t += 0.01
        # An announcement of an earlier period's answer (late) is not this period's.
        probe.answer(130.0, t - 0.01)
        probe.deliver(130.0, t)
        assert not wait_for(lambda: probe.sim_time() > t + 1e-9, 0.3)
        probe.answer(130.0, t)
        assert wait_for(lambda: probe.sim_time() >= t + 0.01 - 1e-9, 2.0)
    probe.destroy_node()
    assert 'lockstep: no stim/delivered' not in (tmp_path / 'plant.log').read_text()
