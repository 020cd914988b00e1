"""
The ``controller`` node: the controller of the current phase, on each joint_states sample.

Thin wrapper around fes_control.controllers.switch.PhaseSwitch and
fes_control.supervisor.follower.PhaseFollower. It follows the supervisor (``phase``, whose
liveliness it watches, and ``phase/per_sample``) and ``stim/state`` (a stimulator fault or
e-stop gives zero), runs the active controller on every valid ``joint_states`` sample and
publishes ``stim/command`` with source, phase, sequence and header.stamp = the sample's stamp:
one command per sample in every phase. In lockstep a sample waits until the supervisor has
answered the previous one, so the phase decided on sample k applies from sample k + 1 on. A lost
supervisor is an alarm with the reaction of docs/contracts.md. When samples stop in FAULT, the
open-loop fallbacks go out on a timer stamped with the node clock. ``/diagnostics`` says who is
in charge and why. Every parameter of config/controllers/controllers.yaml is declared with its
range; a bad value fails at start with its name.
"""

from collections import deque
import math
import time
from typing import Deque, Dict, Mapping, Optional, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from fes_common import diagnostics
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.parameters import declare_float, declare_string, declare_string_list
from fes_common.qos import COMMAND_PUBLISHER_QOS, LATCHED_QOS, PER_SAMPLE_PHASE_QOS, PHASE_QOS
from fes_common.qos import SENSOR_QOS
from fes_control.controllers.channels import DEFAULT_CHANNEL_MUSCLES
from fes_control.controllers.factory import GROUPS, load_config, SCALAR_SPECS
from fes_control.controllers.factory import SIT_DOWN_STRATEGIES, STANDING_STRATEGIES
from fes_control.controllers.params import all_keys, ParamSpec
from fes_control.controllers.phases import FAULT, NAMES
from fes_control.controllers.switch import PhaseSwitch
from fes_control.supervisor.follower import PhaseFollower
from fes_msgs.msg import Phase, StimulationCommand, StimulatorState
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from sensor_msgs.msg import JointState

# An alarm raised between the periodic statuses is published at once, at most this often.
ALARM_REPEAT_S = 0.2
# Lockstep: a sample the supervisor has not answered within this wall time (default of
# lockstep_answer_wait_s) is not waited for any longer; if the supervisor's liveliness has lapsed
# too, it is lost (the plant's own wait for the stimulator is 0.5 s too).
DEFAULT_ANSWER_WAIT_S = 0.5
VERDICT_CHECK_PERIOD_S = 0.05
# Samples queued while waiting for the supervisor, at most (lockstep runs one at a time).
MAX_PENDING_SAMPLES = 20
# A controller that has not heard the latched phase by then says so (it commands zero).
PHASE_WAIT_WARNING_S = 5.0


def declare_specs(node: Node, specs: Mapping[str, ParamSpec]) -> Dict[str, object]:
    """Declare each spec as a ranged double parameter; return {name: value}."""
    return {name: declare_float(node, name, spec.default, spec.low, spec.high, spec.description,
                                read_only=True)
            for name, spec in specs.items()}


def declare_controller_parameters(node: Node) -> Dict[str, object]:
    """Declare every controller parameter and return the flat dotted mapping."""
    values: Dict[str, object] = {}
    for group, specs in GROUPS.items():
        values.update(declare_specs(node, all_keys(group, specs)))
    values.update(declare_specs(node, {spec.name: spec for spec in SCALAR_SPECS}))
    values['channel_muscles'] = declare_string_list(
        node, 'channel_muscles', DEFAULT_CHANNEL_MUSCLES,
        'muscle group per channel 1-8 (docs/contracts.md)', length=8, read_only=True)
    values['standing_strategy'] = declare_string(
        node, 'standing_strategy', 'pid', 'standing controller', STANDING_STRATEGIES,
        read_only=True)
    values['sit_down_strategy'] = declare_string(
        node, 'sit_down_strategy', 'onzoff', 'sitting-down controller', SIT_DOWN_STRATEGIES,
        read_only=True)
    return values


def stamp_seconds(stamp: Time) -> float:
    """Return a builtin_interfaces/Time as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_ns(stamp: Time) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class ControllerNode(Node):
    """Publish the stimulation command of the current phase's controller."""

    def __init__(self) -> None:
        super().__init__('controller')
        cfg = load_config(declare_controller_parameters(self))
        self.switch = PhaseSwitch(cfg)
        period = declare_float(self, 'fallback_period_s', 0.02, 0.005, 0.5,
                               'period of the FAULT fallback commands while no samples come, s '
                               '(the stimulator times out commands older than its own timeout)',
                               read_only=True)
        lost_hold = declare_float(
            self, 'supervisor_lost_hold_s', 10.0, 1.0, 60.0,
            'supervisor lost while standing: time the standing pattern is held open-loop before '
            'every channel ramps to zero over fallback_ramp_down_s, s (chosen)', read_only=True)
        self.max_sample_lead_s = declare_float(
            self, 'max_sample_lead_s', 0.1, 0.001, 1.0,
            'a sample stamped further ahead of the node clock is rejected (a clock fault), s',
            read_only=True)
        self.answer_wait_s = declare_float(
            self, 'lockstep_answer_wait_s', DEFAULT_ANSWER_WAIT_S, 0.05, 30.0,
            "lockstep: wall time a sample waits for a live supervisor's answer to the sample "
            'before it, then runs with the phase known, s (a test of the order on a loaded '
            'machine waits longer)', read_only=True)
        self.sample_period_s = declare_float(
            self, 'lockstep_sample_period_s', 0.01, 0.001, 0.1,
            "lockstep: the sampling period of joint_states (the goniometer's 100 Hz); the "
            "sequence of the controller's first command counts the samples since the session's "
            'start, so no sequence depends on when the controller joined, s', read_only=True)
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        self.follower = PhaseFollower(self.lockstep, lost_hold, cfg.fallback_ramp_down_s)
        self.fallback_period_s = period
        self.started_s = time.monotonic()
        self.phase_received = False
        self.stimulator_blocked = False
        self.sequences: Dict[str, int] = {}
        self.first_sequence = 0     # of the first command (lockstep: the samples before it)
        self.pending: Deque[Tuple[JointState, float]] = deque()
        self.last_stamp_ns: Optional[int] = None
        self.last_step_s = -math.inf
        self.last_command_s: Optional[float] = None
        self.phase_publishers = 0
        self.last_diagnostics_s = -math.inf
        self.last_rejection = ''
        self.counters = dict.fromkeys(
            ('samples', 'samples_rejected', 'samples_waited', 'verdict_wait_timeouts',
             'samples_dropped_waiting', 'commands', 'fallback_commands',
             'incompatible_phase_publishers'), 0)
        self.publisher = self.create_publisher(StimulationCommand, 'stim/command',
                                               COMMAND_PUBLISHER_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(
            Phase, 'phase', self.on_phase, PHASE_QOS,
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=self.on_liveliness, incompatible_qos=self.on_incompatible_phase,
                use_default_callbacks=False))
        self.create_subscription(Phase, 'phase/per_sample', self.on_verdict, PER_SAMPLE_PHASE_QOS)
        self.create_subscription(StimulatorState, 'stim/state', self.on_stimulator_state,
                                 LATCHED_QOS)
        self.create_subscription(JointState, 'joint_states', self.on_joint_states, SENSOR_QOS)
        self.create_timer(period, self.on_timer)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(VERDICT_CHECK_PERIOD_S, self.on_verdict_check, clock=steady)
        self.create_timer(diagnostics.PERIOD_S, self.publish_diagnostics, clock=steady)
        self.get_logger().info(
            f'standing: {self.switch.standing.name}, sitting down: {self.switch.sit_down.name}'
            f'{", lockstep: samples wait for the supervisor" if self.lockstep else ""}')

    def now_s(self) -> float:
        """Return the node clock (sim time in lockstep) in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _select(self, phase: int, previous_phase: int) -> None:
        if self.switch.set_phase(phase, previous_phase, self.stimulator_blocked):
            self.get_logger().info(
                f'phase {NAMES.get(phase, phase)}: source {self.switch.active.name}')

    # -- the supervisor ----------------------------------------------------------------------
    def on_phase(self, msg: Phase) -> None:
        """Take a transition (applied at once in real time, by sample in lockstep)."""
        if msg.phase not in NAMES or msg.previous_phase not in NAMES:
            self.get_logger().error(f'unknown phase {msg.phase} ignored')
            return
        self.phase_received = True
        self.follower.on_phase(msg.phase, msg.previous_phase, self.sole_publisher('phase'))
        if not self.lockstep:
            self._select(*self.follower.effective(self.now_s()))

    def on_verdict(self, msg: Phase) -> None:
        """Take the supervisor's phase after one sample; run the samples waiting for it."""
        if msg.phase not in NAMES or msg.previous_phase not in NAMES:
            return
        self.follower.on_verdict(stamp_ns(msg.header.stamp), msg.phase, msg.previous_phase,
                                 self.sole_publisher('phase/per_sample'))
        self.drain()

    def publisher_count(self, topic: str) -> int:
        """
        Return how many publishers ``topic`` has (``phase`` or ``phase/per_sample``).

        The graph knows of a publisher before its first message arrives, and the liveliness
        count catches one the graph has not shown yet. A publisher whose liveliness lapsed
        still counts: it may be a stalled supervisor that comes back, and the other one may
        be the stray. So a crashed supervisor's endpoints, which stay in the graph until DDS
        drops its participant (about 20 s here), keep a restarted one from being followed
        until then; the reaction to the loss runs meanwhile.
        """
        return max(self.count_publishers(topic), self.phase_publishers)

    def sole_publisher(self, topic: str) -> bool:
        """Return False, with an alarm at once, while ``topic`` has more than one publisher."""
        count = self.publisher_count(topic)
        if count > 1:
            self.get_logger().error(
                f'{count} publishers of {topic}: only FAULT and ESTOP are followed until one '
                'is left', throttle_duration_sec=1.0)
            if time.monotonic() - self.last_diagnostics_s > ALARM_REPEAT_S:
                self.publish_diagnostics()
        return count <= 1

    def on_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        """Take a liveliness change of the supervisor's phase publisher (came, went, stalled)."""
        was_lost = self.follower.loss is not None
        self.phase_publishers = info.alive_count
        self.follower.on_liveliness(self.now_s(), info.alive_count > 0)
        if info.alive_count > 1:
            self.sole_publisher('phase')
        if self.follower.loss is not None and not was_lost:
            self.get_logger().error(f'ALARM: {self.follower.last_loss}')
            self.publish_diagnostics()
        elif info.alive_count == 0 and self.follower.seen_alive and self.follower.loss is None:
            self.get_logger().warning('the liveliness of the supervisor lapsed: it is lost if '
                                      f'it leaves a sample unanswered for {self.answer_wait_s} s')
            self.publish_diagnostics()
        elif was_lost and info.alive_count > 0:
            self.get_logger().warning('the supervisor is alive again')
        if not self.lockstep or self.follower.loss is not None:
            self._select(*self.follower.effective(self.now_s()))
        self.drain()

    def on_incompatible_phase(self, info: object) -> None:
        """Report a phase publisher without the liveliness contract (it is not heard)."""
        self.counters['incompatible_phase_publishers'] += 1
        self.get_logger().error('a publisher of phase without the liveliness contract '
                                '(fes_common.qos.PHASE_QOS) is ignored')
        self.publish_diagnostics()

    def on_stimulator_state(self, msg: StimulatorState) -> None:
        """Track whether the stimulator is faulted or e-stopped (then the output is zero)."""
        blocked = msg.device_state == StimulatorState.DEVICE_FAULT or msg.envelope_state in (
            StimulatorState.ENVELOPE_FAULT, StimulatorState.ENVELOPE_ESTOP)
        if blocked != self.stimulator_blocked:
            self.stimulator_blocked = blocked
            self._select(self.switch.phase, self.switch.previous_phase)

    # -- samples -----------------------------------------------------------------------------
    def on_joint_states(self, msg: JointState) -> None:
        """Queue the sample; run it once the supervisor has answered the one before (lockstep)."""
        self.pending.append((msg, time.monotonic()))
        if len(self.pending) > MAX_PENDING_SAMPLES:
            self.pending.popleft()
            self.counters['samples_dropped_waiting'] += 1
        if not self.follower.ready():
            self.counters['samples_waited'] += 1
        self.drain()

    def drain(self) -> None:
        """Run the queued samples that may run."""
        while self.pending and self.follower.ready():
            self.process(self.pending.popleft()[0])

    def on_verdict_check(self) -> None:
        """Stop waiting for a supervisor that leaves a sample unanswered for long (lockstep)."""
        if not (self.pending and time.monotonic() - self.pending[0][1] > self.answer_wait_s):
            return
        if self.follower.unanswered(self.now_s()):
            self.get_logger().error(f'ALARM: {self.follower.last_loss}')
            self.publish_diagnostics()
        else:
            self.counters['verdict_wait_timeouts'] += 1
            self.get_logger().warning(
                f'lockstep: no phase/per_sample answer within {self.answer_wait_s} s from a live '
                'supervisor; running the sample with the phase known', throttle_duration_sec=1.0)
        self.process(self.pending.popleft()[0])
        self.drain()

    def process(self, msg: JointState) -> None:
        """Run the controller of the sample's phase on it and publish the command."""
        stamp = stamp_ns(msg.header.stamp)
        problem = self._stamp_problem(stamp)
        if problem is None:
            t_s = stamp_seconds(msg.header.stamp)
            self._select(*self.follower.for_sample(stamp, self.now_s()))
            positions = dict(zip(msg.name, msg.position))
            velocities = dict(zip(msg.name, msg.velocity))
            problem = self._sample_problem(positions, velocities)
        if problem is not None:
            self.counters['samples_rejected'] += 1
            self.last_rejection = problem
            self.get_logger().warning(f'sample rejected ({problem}); '
                                      f"{self.counters['samples_rejected']} so far",
                                      throttle_duration_sec=1.0)
            return
        if self.lockstep and not self.sequences:
            # The first command counts from the session's first sample (stamp 0), as if this
            # controller had answered every sample before it (sitting: nothing can have stood
            # up before the graph was up), so its sequences repeat whenever it joined.
            self.first_sequence = max(0, int(round(t_s / self.sample_period_s))) % (1 << 32)
        self.last_stamp_ns = stamp
        self.counters['samples'] += 1
        self.step_and_publish(msg.header.stamp, t_s, positions, velocities)

    def _stamp_problem(self, stamp: int) -> Optional[str]:
        # Equal stamps are fine: a sensor node stamps the frames of one serial read alike.
        if self.last_stamp_ns is not None and stamp < self.last_stamp_ns:
            return 'stamped before the previous sample'
        now_ns = self.get_clock().now().nanoseconds
        lead_s = (stamp - now_ns) * 1e-9
        if now_ns > 0 and lead_s > self.max_sample_lead_s:
            return f'stamped {lead_s:.3f} s ahead of the clock'
        return None

    def _sample_problem(self, positions: Mapping[str, float],
                        velocities: Mapping[str, float]) -> Optional[str]:
        if not self.switch.needs_knee:
            return None
        for name in ('knee_left', 'knee_right'):
            if name not in positions or name not in velocities:
                return f'{name} missing'
            if not (math.isfinite(positions[name]) and math.isfinite(velocities[name])):
                return f'{name} not finite'
        return None

    def on_timer(self) -> None:
        """While samples have stopped, publish the open-loop fallback on the node clock."""
        waited_s = time.monotonic() - self.started_s
        if not self.phase_received and waited_s > PHASE_WAIT_WARNING_S:
            # The latched phase reaches a new subscriber within a second or two (discovery).
            self.get_logger().warning(f'no phase from the supervisor after {waited_s:.0f} s: '
                                      'commanding as SITTING (zero)', throttle_duration_sec=5.0)
        now = self.get_clock().now()
        now_s = now.nanoseconds * 1e-9
        if now.nanoseconds == 0:
            return
        self._select(*self.follower.effective(now_s))
        if self.switch.phase != FAULT:
            return
        if self.last_command_s is not None \
                and now_s - self.last_command_s < self.fallback_period_s:
            return
        self.counters['fallback_commands'] += 1
        nan = {'knee_left': math.nan, 'knee_right': math.nan}
        self.step_and_publish(now.to_msg(), now_s, nan, nan)

    def step_and_publish(self, stamp: Time, t_s: float, positions: Mapping[str, float],
                         velocities: Mapping[str, float]) -> None:
        """Step the active controller at ``t_s`` (never backwards) and publish its command."""
        t_s = max(t_s, self.last_step_s)
        self.last_step_s = t_s
        self.last_command_s = self.now_s()
        pulse_width, current = self.switch.step(t_s, positions, velocities)
        self.publish(stamp, pulse_width, current)

    def publish(self, stamp: Time, pulse_width: np.ndarray, current: np.ndarray) -> None:
        """
        Publish one command from the active source.

        Its ``phase`` is the supervisor's phase the command was computed in (while the
        supervisor is lost, the last one it published), so the stimulator, which checks it
        against the phase it heard, accepts the fallback of a lost supervisor too.
        """
        source = self.switch.active.name
        sequence = self.sequences.get(source, 0 if self.sequences else self.first_sequence)
        self.sequences[source] = (sequence + 1) % (1 << 32)
        msg = StimulationCommand()
        msg.header.stamp = stamp
        msg.source = source
        msg.phase = self.follower.label()
        msg.sequence = sequence
        msg.pulse_width_us = [float(v) for v in pulse_width]
        msg.current_ma = [float(v) for v in current]
        self.counters['commands'] += 1
        self.publisher.publish(msg)

    def publish_diagnostics(self) -> None:
        """Publish the controller in charge, the supervisor's liveliness and the counters."""
        self.last_diagnostics_s = time.monotonic()
        follower = self.follower
        loss = follower.loss
        if loss is not None:
            level, message = diagnostics.ERROR, f'{follower.last_loss} ({self.switch.active.name})'
        elif self.publisher_count('phase') > 1:
            level = diagnostics.ERROR
            message = 'several phase publishers: only FAULT and ESTOP followed'
        elif follower.seen_alive and not follower.alive:
            level, message = diagnostics.WARN, 'supervisor liveliness lapsed'
        elif self.counters['incompatible_phase_publishers']:
            level = diagnostics.WARN
            message = 'a phase publisher without the liveliness contract was ignored'
        elif not follower.seen_alive:
            level, message = diagnostics.WARN, 'no supervisor yet: commanding zero'
        else:
            level = diagnostics.OK
            message = f'{NAMES[follower.phase]}: {self.switch.active.name}'
        values = {
            'source': self.switch.active.name, 'supervisor_phase': NAMES[follower.phase],
            'controller_phase': NAMES[self.switch.phase],
            'previous_phase': NAMES[self.switch.previous_phase],
            'supervisor_alive': follower.alive, 'phase_publishers': self.phase_publishers,
            'per_sample_publishers': self.count_publishers('phase/per_sample'),
            'loss_reaction': loss.reaction if loss is not None else '',
            'last_loss': follower.last_loss, 'stimulator_blocked': self.stimulator_blocked,
            'lockstep': self.lockstep, 'last_rejection': self.last_rejection,
            **self.counters, **follower.counters}
        self.diagnostics.publish(diagnostics.diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: output', level,
            message, values))


def main(args: Optional[list] = None) -> None:
    """Run the controller node."""
    run_node(ControllerNode, args)


if __name__ == '__main__':
    main()
