"""
The ``plant`` node: the simulated patient between the emulated stimulator and the sensor nodes.

Subscribes ``stim/delivered`` (fes_msgs/StimulationPulses); publishes ``plant/raw/<board>``
(fes_msgs/AcquisitionFrame: noisy, quantised counts per docs/contracts.md),
``plant/truth/joint_states``, ``plant/truth/body_pose`` and ``plant/truth/handles/<side>``.
Two modes:

* ``realtime``: a wall timer integrates one control period per tick;
* ``lockstep``: the node owns ``/clock``. For each period it publishes ``/clock`` at the
  period's start, then the period's raw frames, and integrates the period once the emulated
  device has delivered the stimulator's answer to the period's command: once the stimulator
  announces its answers (``stim/answer``, in lockstep), the delivery with the pulse widths and
  currents of the period's answer; before that (or without such a stimulator), the first
  ``stim/delivered`` stamped at or after the period's start. After ``lockstep.wait_timeout_s``
  of wall time without it, it integrates with the newest delivered pulses and counts a lockstep
  timeout.

The physics is fes_plant_sim.plant.Plant; this node only moves messages.
"""

import array
from dataclasses import replace
import math
import time
from typing import List, NamedTuple, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from fes_common import diagnostics
from fes_common.contract import DEFAULT_CHANNEL_MUSCLES, JOINT_NAMES, SIDES
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.parameters import (declare_bool, declare_float, declare_int, declare_string,
                                   declare_string_list, ParameterError)
from fes_common.qos import COMMAND_QOS, DELIVERY_QOS, SENSOR_QOS
from fes_msgs.msg import AcquisitionFrame, StimulationPulses
from fes_plant_sim import batch, patient, sensors
from fes_plant_sim.plant import Plant, TrialConditions
from geometry_msgs.msg import WrenchStamped
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState


CLOCK_REPEAT_S = 0.1   # lockstep: repeat the waiting /clock this often (wall time)


class Delivered(NamedTuple):
    """One stim/delivered message, as the plant takes it."""

    pulse_width_us: np.ndarray
    current_ma: np.ndarray
    frequency_hz: np.ndarray
    pulses_per_period: List[int]


def _set_stamp(stamp: object, seconds: float) -> None:
    """Write ``seconds`` into a builtin_interfaces/Time in place, to the nearest nanosecond."""
    stamp.sec, stamp.nanosec = divmod(int(round(seconds * 1e9)), 1_000_000_000)


def _counts(values: np.ndarray) -> array.array:
    """Return int32 counts as the array the message field keeps (no conversion per element)."""
    counts = array.array('i')
    counts.frombytes(np.ascontiguousarray(values, dtype=np.int32).tobytes())
    return counts


class PlantNode(Node):
    """Thin rclpy wrapper around Plant: parameters, topics, real-time or lockstep stepping."""

    def __init__(self) -> None:
        super().__init__('plant')
        name = declare_string(self, 'profile', 'p3_paper000',
                              'patient profile: a name in config/patients or a YAML path')
        try:
            profile = patient.load_named(name)
        except patient.ProfileError as error:
            raise ParameterError('profile', str(error)) from None
        self.mode = declare_string(self, 'mode', 'realtime', 'stepping mode',
                                   choices=('realtime', 'lockstep'))
        self.period = declare_float(self, 'control_period_s', 0.01, 0.005, 0.05,
                                    'integration period per stimulation update (s)')
        self.wait_timeout = declare_float(self, 'lockstep.wait_timeout_s', 0.5, 0.001, 10.0,
                                          'lockstep: wall time to wait for stim/delivered (s)')
        posture = declare_string(self, 'initial_posture', 'seated', 'posture at start',
                                 choices=('seated', 'standing'))
        seed = declare_int(self, 'seed', 0, 0, 2 ** 31 - 1,
                           'seed of the patient variation and the sensor noise')
        vary = declare_bool(self, 'vary_patient', True,
                            'draw arm share, arm reaction, spasticity and strengths from the seed '
                            '(as trial 0 of a batch with this seed), else the profile means')
        noise = declare_bool(self, 'noise', True, 'add sensor noise before quantisation')
        share = declare_float(self, 'arm_share', -1.0, -1.0, 1.0,
                              'share of body weight the arms carry at rest (-1: drawn from the '
                              'seed, or the profile mean)')
        channels = declare_string_list(self, 'channel_muscles', list(DEFAULT_CHANNEL_MUSCLES),
                                       'muscle per stimulation channel (or none)', length=8)
        # The batch's draw for trial 0 of this seed: conditions and the noise seed.
        conditions, noise_seed = batch.draw_trial(
            profile, batch.trial_seed(seed, 0), vary)
        conditions = conditions or TrialConditions.nominal(profile)
        if share >= 0.0:
            conditions = replace(conditions, arm_share=share)
        try:
            self.plant = Plant(profile, conditions=conditions, channel_muscles=channels)
        except ValueError as error:
            raise ParameterError('channel_muscles', str(error)) from None
        self.plant.reset(posture)
        self.rng = np.random.default_rng(noise_seed) if noise else None
        lockstep = self.mode == 'lockstep'
        # Lockstep: reliable and deep enough that a subscriber a second behind loses nothing.
        raw_qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE) if lockstep \
            else SENSOR_QOS
        self.raw_pubs = {b: self.create_publisher(AcquisitionFrame, f'plant/raw/{b}', raw_qos)
                         for b in sensors.BOARDS}
        self.sequence = dict.fromkeys(sensors.BOARDS, 0)
        self.truth_pub = self.create_publisher(JointState, 'plant/truth/joint_states', SENSOR_QOS)
        # Every coordinate of the model (pelvis position and pitch too): what a viewer draws.
        self.pose_pub = self.create_publisher(JointState, 'plant/truth/body_pose', SENSOR_QOS)
        self.handle_pubs = {s: self.create_publisher(WrenchStamped, f'plant/truth/handles/{s}',
                                                     SENSOR_QOS) for s in SIDES}
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', 10) if lockstep else None
        # The period's messages, built once and refilled each period (publish copies them out).
        self.frames = {board: [AcquisitionFrame(board=board) for _ in sensors.sample_offsets(
            board, self.period)] for board in sensors.BOARDS}
        for board, frames in self.frames.items():
            for frame in frames:
                frame.header.frame_id = board
        self.offsets = {board: sensors.sample_offsets(board, self.period)
                        for board in sensors.BOARDS}
        self.clock_msg = ClockMsg()
        self.truth_msg = JointState(name=list(JOINT_NAMES))
        self.pose_msg = JointState(name=list(self.plant.body_pose()))
        self.wrench_msgs = {side: WrenchStamped() for side in SIDES}
        for side, wrench in self.wrench_msgs.items():
            wrench.header.frame_id = f'handle_{side}'
        self.create_subscription(StimulationPulses, 'stim/delivered', self._on_pulses,
                                 COMMAND_QOS)
        # Lockstep: the stimulator's announcement of the output it wrote for each command.
        # Once one has been heard, a period is integrated with the delivery of its answer.
        self.answers_heard = False
        self.answer: Optional[Tuple[np.ndarray, np.ndarray]] = None   # of the period waited on
        self.since_advance: List[Delivered] = []     # deliveries since the last advance
        self.latest: Optional[Delivered] = None      # the newest delivery
        if lockstep:
            self.create_subscription(StimulationPulses, 'stim/answer', self._on_answer,
                                     DELIVERY_QOS)
        self.last_stamp_s = -math.inf
        self.bad_messages = 0
        self.lockstep_timeouts = 0
        self.periods = 0
        self.settled = False
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._timeouts_reported = 0
        self.create_timer(diagnostics.PERIOD_S, self.publish_diagnostics, clock=wall)
        if lockstep:
            self.waiting_since = time.monotonic()
            self.last_clock_repeat = 0.0
            self._publish_period()
            # Timeouts and /clock repeats only (a delivery steps the plant from its callback):
            # checked a few times per bound, not every few ms, so the executor is not woken
            # for nothing between periods (at 5 ms, about a quarter of this node's CPU).
            self.timer = self.create_timer(min(CLOCK_REPEAT_S, self.wait_timeout) / 4.0,
                                           self._lockstep_tick, clock=wall)
        else:
            self.wall_start = self.get_clock().now().nanoseconds * 1e-9
            self.timer = self.create_timer(self.period, self._realtime_tick, clock=wall)
        self.get_logger().info(
            f"plant '{profile.name}' in {self.mode} mode, period {self.period} s, "
            f'{posture}, seed {seed}: arm share {conditions.arm_share:.2f}, spasticity x'
            f'{conditions.spasticity_scale:.2f}, strengths x'
            f'{", ".join(f"{x:.2f}" for x in conditions.strength_scale)}')

    # ------------------------------------------------------------------------- callbacks
    def publish_diagnostics(self) -> None:
        """Publish the simulated time, the lockstep timeouts and bad messages on /diagnostics."""
        level, message = diagnostics.OK, f'{self.mode}: t = {self.plant.t:.2f} s'
        if self.lockstep_timeouts > self._timeouts_reported:
            level, message = diagnostics.WARN, (
                f'lockstep: {self.lockstep_timeouts - self._timeouts_reported} periods without '
                'stim/delivered since the last status')
        self._timeouts_reported = self.lockstep_timeouts
        self._diagnostics.publish(diagnostics.diagnostic_array(
            self.get_clock().now().to_msg(), self.get_name(), level, message, {
                'mode': self.mode, 'simulated_time_s': f'{self.plant.t:.3f}',
                'periods': self.periods, 'lockstep_timeouts': self.lockstep_timeouts,
                'bad_messages': self.bad_messages}))

    def _malformed(self, topic: str, pw: np.ndarray, cur: np.ndarray, freq: np.ndarray) -> bool:
        finite = bool(np.all(np.isfinite(pw)) and np.all(np.isfinite(cur)) and
                      np.all(np.isfinite(freq)))
        if pw.shape == (8,) and cur.shape == (8,) and freq.shape == (8,) and finite:
            return False
        self.bad_messages += 1
        self.get_logger().warning(
            f'{topic}: malformed message ignored ({self.bad_messages} so far)',
            throttle_duration_sec=1.0)
        return True

    def _on_pulses(self, msg: StimulationPulses) -> None:
        delivered = Delivered(np.asarray(msg.pulse_width_us, float),
                              np.asarray(msg.current_ma, float),
                              np.asarray(msg.frequency_hz, float), list(msg.pulses_per_period))
        if self._malformed('stim/delivered', delivered.pulse_width_us, delivered.current_ma,
                           delivered.frequency_hz):
            return
        self.last_stamp_s = Time.from_msg(msg.header.stamp).nanoseconds * 1e-9
        self.latest = delivered
        if self.clock_pub is not None and self.answers_heard:
            # The period waits for the delivery of its command's answer (_advance_if_answered).
            self.since_advance.append(delivered)
            self._advance_if_answered()
            return
        self._take(delivered)
        if self.clock_pub is not None and self.last_stamp_s >= self.plant.t - 1e-9:
            self._lockstep_advance()   # the awaited pulses: step now, not on the next tick

    def _on_answer(self, msg: StimulationPulses) -> None:
        """
        Take the stimulator's answer to a command: the output it wrote to the device for it.

        The period's answer is the first stamped at or after its start (its command's stamp is
        the period's sample). Answers of earlier periods (late, after a lockstep timeout) are
        ignored.
        """
        width = np.asarray(msg.pulse_width_us, float)
        current = np.asarray(msg.current_ma, float)
        if self._malformed('stim/answer', width, current, np.zeros(8)):
            return
        self.answers_heard = True
        stamp_s = Time.from_msg(msg.header.stamp).nanoseconds * 1e-9
        if self.answer is None and stamp_s >= self.plant.t - 1e-9:
            self.answer = (width, current)
            self._advance_if_answered()

    def _advance_if_answered(self) -> None:
        """
        Integrate the period once the device has delivered what the stimulator wrote for it.

        The device reports a delivery for every packet it executes, and the stimulator's link
        writes some on the wall clock (the keep-alive; repairs): which of them come before the
        answer, and so whether one is stamped in the period, depends on wall-clock timing. The
        answer's delivery is the one with the answer's pulse widths and currents among those
        since the period began (it cannot come earlier: its command answers this period's
        sample). A delivery that does not match (the device I/O limiting the output on the wall
        clock, a packet lost) leaves the period to the lockstep timeout, with the newest
        delivery.
        """
        if self.answer is None:
            return
        width, current = self.answer
        for delivered in self.since_advance:
            if np.array_equal(delivered.pulse_width_us, width) and \
                    np.array_equal(delivered.current_ma, current):
                self._take(delivered)
                self._lockstep_advance()
                return

    def _take(self, delivered: 'Delivered') -> None:
        """Integrate from now on with these delivered pulses."""
        self.plant.set_stimulation(delivered.pulse_width_us, delivered.current_ma,
                                   delivered.frequency_hz, delivered.pulses_per_period)
        if self.periods == 0 and not self.settled:
            # Start of a session: the patient was already in the initial posture with this
            # stimulation (a standing start does not begin with relaxed muscles).
            self.plant.muscles.settle()
            self.settled = True

    def _realtime_tick(self) -> None:
        self.plant.advance(self.period)
        self.periods += 1
        self._publish_period(self.wall_start)

    def _lockstep_tick(self) -> None:
        # Timeouts only: an awaited stim/delivered steps the plant from its callback.
        start = self.plant.t
        waited = time.monotonic() - self.waiting_since
        if waited < self.wait_timeout:
            # Repeat /clock (same time, harmless) in case a late joiner missed it.
            if waited - self.last_clock_repeat >= CLOCK_REPEAT_S:
                self.last_clock_repeat = waited
                _set_stamp(self.clock_msg.clock, start)
                self.clock_pub.publish(self.clock_msg)
            return
        self.lockstep_timeouts += 1
        self.get_logger().warning(
            f'lockstep: no stim/delivered for t = {start:.3f} s within '
            f'{self.wait_timeout} s; integrating with the last pulses '
            f'({self.lockstep_timeouts} timeouts)', throttle_duration_sec=1.0)
        if self.answers_heard and self.latest is not None:
            self._take(self.latest)
        self._lockstep_advance()

    def _lockstep_advance(self) -> None:
        self.answer = None
        self.since_advance = []
        self.plant.advance(self.period)
        self.periods += 1
        self._publish_period()
        self.waiting_since = time.monotonic()
        self.last_clock_repeat = 0.0

    # ------------------------------------------------------------------------- publishing
    def _publish_period(self, offset_s: float = 0.0) -> None:
        """
        Publish /clock (lockstep), then the raw frames of the period starting now and truth.

        /clock goes first so that every node's clock reads the period's start before the
        period's samples reach it: the emulated device then stamps the pulses it delivers for
        this period at or after the start, which is what the lockstep wait looks for.
        """
        start_s = offset_s + self.plant.t
        if self.clock_pub is not None:
            _set_stamp(self.clock_msg.clock, start_s)
            self.clock_pub.publish(self.clock_msg)
        for board, board_spec in sensors.BOARDS.items():
            values = sensors.true_values(board, self.plant)
            for frame, offset in zip(self.frames[board], self.offsets[board]):
                _set_stamp(frame.header.stamp, start_s + offset)
                frame.sequence = self.sequence[board] % (2 ** 32)
                frame.counts = _counts(sensors.encode(board_spec, values, self.rng))
                self.sequence[board] += 1
                self.raw_pubs[board].publish(frame)
        angles, rates = self.plant.joint_states()
        truth = self.truth_msg
        _set_stamp(truth.header.stamp, start_s)
        truth.position = [angles[n] for n in JOINT_NAMES]
        truth.velocity = [rates[n] for n in JOINT_NAMES]
        self.truth_pub.publish(truth)
        body = self.pose_msg
        _set_stamp(body.header.stamp, start_s)
        body.position = list(self.plant.body_pose().values())
        self.pose_pub.publish(body)
        forces = self.plant.handle_forces()
        for index, side in enumerate(SIDES):
            wrench = self.wrench_msgs[side]
            _set_stamp(wrench.header.stamp, start_s)
            force = wrench.wrench.force
            force.x, force.y, force.z = (float(f) for f in forces[3 * index:3 * index + 3])
            self.handle_pubs[side].publish(wrench)


def main(args: Optional[List[str]] = None) -> None:
    """Run the plant node (on rclpy's EventsExecutor)."""
    # The EventsExecutor takes about a sixth off this node's time per lockstep period against
    # the SingleThreadedExecutor (./fes bench plant). This node runs only in simulation, so no
    # patient depends on it; the nodes of a real session keep the SingleThreadedExecutor.
    # rclpy 7.1.6's EventsExecutor crashes when an entity with event callbacks is destroyed
    # while it spins (ros2/rclpy#1644), as in the stimulator's lifecycle transitions, and when
    # a task (a coroutine callback) raises in an executor of one node (ros2/rclpy#1641). This
    # node creates all its entities once, none with event callbacks, and has no coroutine
    # callbacks: keep it so.
    run_node(PlantNode, args, make_executor=EventsExecutor)


if __name__ == '__main__':
    main()
