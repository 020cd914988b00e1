"""
The ``stimulator`` lifecycle node: the last software guard between the controllers and a RehaStim.

Unconfigured: no device I/O. Inactive: the device I/O process runs, link up, state published, no
output. Active: output allowed. Activation arms the envelope; after an emergency stop or a fault
only ``stimulator/rearm`` resumes stimulation. With ``autostart`` the node configures itself at
start and activates as soon as the device link is up (there is no lifecycle manager in this
stack). The logic is in ``StimulatorCore``; the serial port, the acks, the keep-alive and the
wall-clock guards are in the guardian process (``fes_stimulator.guardian``), which no ROS call
can stall. This class only declares parameters, moves messages and runs the timers. The
envelope's time is the node clock (so a lockstep graph on /clock is deterministic), guarded by
the steady wall clock: the timers run on the steady clock, and if the node clock stops advancing
while stimulating, ``EnvelopeClock`` advances on wall time so the command timeout still ramps the
output down.
"""

import os
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from fes_common import diagnostics
from fes_common import parameters as p
from fes_common.contract import (DEFAULT_CHANNEL_MUSCLES, DEVICE_LIMITS, ESTOP, FAULT,
                                 MUSCLE_GROUPS, NO_MUSCLE, NUM_CHANNELS, PROTOCOLS,
                                 SCIENCEMODE2, SIDES)
from fes_common.node_main import run_node
from fes_common.nodes import LifecycleNode
from fes_common.qos import COMMAND_QOS, DELIVERY_QOS, LATCHED_QOS, PHASE_QOS
from fes_msgs.msg import Phase, StimulationCommand, StimulationPulses, StimulatorState
from fes_stimulator import parameter_checks, sciencemode1, sciencemode2
from fes_stimulator.command_authority import (Authority, AuthorityConfig, Endpoint,
                                              fully_qualified, REACTIONS)
from fes_stimulator.envelope import EnvelopeConfig, EnvelopeState, SafetyEnvelope
from fes_stimulator.guardian import GuardianConfig
from fes_stimulator.guardian_client import GuardianProcess
from fes_stimulator.link import LinkConfig
from fes_stimulator.protocols import make_protocol
from fes_stimulator.stimulator_core import (CommandFilter, EnvelopeClock, FilterConfig,
                                            StimulatorCore)
from lifecycle_msgs.srv import ChangeState
import rclpy.clock
from rclpy.event_handler import QoSLivelinessChangedInfo, SubscriptionEventCallbacks
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import State, TransitionCallbackReturn
from std_srvs.srv import Trigger

DIAGNOSTIC_LEVELS = {0: diagnostics.OK, 1: diagnostics.WARN, 2: diagnostics.ERROR}
ESTOP_CONFIRM_WAIT_S = 0.2    # the emergency_stop service waits this long for the device's answer
GRAPH_READ_PERIOD_S = 0.1     # the graph's publishers are read at least this often
# While the device link is down, at most one error line per this many seconds (chosen): a wrong
# port is said at once and again while it lasts, not only on /diagnostics.
LINK_DOWN_LOG_PERIOD_S = 5.0
# The device states of fes_msgs/StimulatorState by name, for /diagnostics (read by people).
DEVICE_STATE_NAMES = {getattr(StimulatorState, name): name[len('DEVICE_'):]
                      for name in dir(StimulatorState) if name.startswith('DEVICE_')}


def check_muscle(name: str, index: int) -> None:
    """Raise ParameterError unless ``name`` is 'none' or <group>_<side>."""
    group, _, side = name.rpartition('_')
    if name != NO_MUSCLE and (group not in MUSCLE_GROUPS or side not in SIDES):
        raise p.ParameterError('channel_muscles', f"element {index} '{name}' is not "
                               f"'{NO_MUSCLE}' or "
                               f'<{"|".join(MUSCLE_GROUPS)}>_<{"|".join(SIDES)}>')


class StimulatorNode(LifecycleNode):
    """Lifecycle driver node of the RehaStim with its safety envelope."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('stimulator', **kwargs)
        self._declare_parameters()
        parameter_checks.freeze_use_sim_time(self)
        parameter_checks.check_finite(self)
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        self._steady = rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME)
        self._envelope_clock = EnvelopeClock(self.clock_stall_s)
        self.core: Optional[StimulatorCore] = None
        self.io: Optional[GuardianProcess] = None
        self._phase: Optional[int] = None
        self._latch: Optional[tuple] = None     # (state, reason) kept across cleanup
        self._last_fault = ''
        self._last_alarm = ''
        self._phase_stamp_s = 0.0
        self.authority = Authority(self.authority_config)
        self._graph_read_s = -GRAPH_READ_PERIOD_S
        self._guard_change_state()
        self._state_pub = self.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Lockstep: each command's answer is announced on stim/answer, so that the plant
        # integrates each period with the delivery of its answer.
        self._answer_pub = self.create_publisher(StimulationPulses, 'stim/answer',
                                                 DELIVERY_QOS) if self.lockstep else None
        # The phase first: a transition and a command ready at once are taken in this order
        # (the executor takes ready subscriptions in the order they were created; in lockstep
        # commands are judged by the phase in force at their stamp, whatever the order).
        self._phase_refused = False
        self._retake_sub = None           # see _retake_phase
        self._retake_done = False
        self._subscribe_phase()
        self._command_sub = self.create_subscription(StimulationCommand, 'stim/command',
                                                     self._on_command, COMMAND_QOS)
        self.incompatible_phase_publishers = 0
        self.create_service(Trigger, 'emergency_stop', self._on_emergency_stop)
        self.create_service(Trigger, 'stimulator/rearm', self._on_rearm)
        self.create_timer(self.update_period_s, self._on_tick, clock=self._steady)
        self.create_timer(self.diagnostics_period_s, self._publish_diagnostics,
                          clock=self._steady)
        if self.autostart:
            self.trigger_configure()

    # --- parameters ---------------------------------------------------------------------------

    def _declare_parameters(self) -> None:
        self.protocol = p.declare_string(self, 'protocol', SCIENCEMODE2,
                                         'serial protocol of the device', PROTOCOLS, True)
        self.port = p.declare_string(self, 'port', '/dev/ttyUSB0',
                                     'serial device path (or an emulator pty link)',
                                     read_only=True)
        self.autostart = p.declare_bool(self, 'autostart', False,
                                        'configure at start, activate once the link is up',
                                        read_only=True)
        self.muscles = p.declare_string_list(self, 'channel_muscles',
                                             list(DEFAULT_CHANNEL_MUSCLES),
                                             'muscle_side driven by channels 1..8, or none',
                                             NUM_CHANNELS, True)
        for index, name in enumerate(self.muscles):
            check_muscle(name, index)
        if all(m == NO_MUSCLE for m in self.muscles):
            raise p.ParameterError('channel_muscles', 'no channel drives a muscle')
        device = DEVICE_LIMITS[self.protocol]
        caps = parameter_checks.rise_caps(device)
        self.max_width = p.declare_float_list(
            self, 'max_pulse_width_us', [0.0] * NUM_CHANNELS,
            'patient maximum pulse width per channel (palpation test), us', NUM_CHANNELS, 0.0,
            device.max_pulse_width_us, True)
        self.max_current = p.declare_float_list(
            self, 'max_current_ma', [0.0] * NUM_CHANNELS,
            'patient maximum current per channel, mA', NUM_CHANNELS, 0.0,
            device.max_current_ma, True)
        self.area = p.declare_float_list(self, 'electrode_area_cm2', [50.0] * NUM_CHANNELS,
                                         'electrode area per channel, cm^2', NUM_CHANNELS, 1.0,
                                         1000.0, True)
        self.frequency_hz = p.declare_float(self, 'frequency_hz', 20.0, 1.0, 100.0,
                                            'stimulation (channel list) frequency, Hz',
                                            read_only=True)
        self.update_period_s = p.declare_float(self, 'update_period_s', 0.01, 0.002, 0.5,
                                               'envelope update and state period, s', True)
        self.diagnostics_period_s = p.declare_float(
            self, 'diagnostics_period_s', diagnostics.PERIOD_S, 0.1, 10.0,
            '/diagnostics period, s', True)
        parameter_checks.check_finite(self)    # before the envelope's own checks, by name
        self.envelope_config = EnvelopeConfig(
            max_pulse_width_us=[w if m != NO_MUSCLE else 0.0
                                for w, m in zip(self.max_width, self.muscles)],
            max_current_ma=[c if m != NO_MUSCLE else 0.0
                            for c, m in zip(self.max_current, self.muscles)],
            device=device,
            rise_pulse_width_us_s=p.declare_float(
                self, 'envelope.max_rise_pulse_width_us_s', 2000.0, 1.0, caps.width_us_s,
                'bound on the rate of increase of pulse width, us/s (at most the device '
                f'maximum in {parameter_checks.SHORTEST_RAMP_S} s)', True),
            rise_current_ma_s=p.declare_float(
                self, 'envelope.max_rise_current_ma_s', 500.0, 1.0, caps.current_ma_s,
                'bound on the rate of increase of current, mA/s (at most the device maximum '
                f'in {parameter_checks.SHORTEST_RAMP_S} s)', True),
            rise_charge_nc_s=p.declare_float(
                self, 'envelope.max_rise_charge_nc_s', 200000.0, 100.0, caps.charge_nc_s,
                'bound on the rate of increase of charge per pulse (width x current), nC/s (at '
                f'most the device maximum in {parameter_checks.SHORTEST_RAMP_S} s)', True),
            command_timeout_s=p.declare_float(
                self, 'timeout.command_timeout_s', 0.1, 0.01, 5.0,
                'silence of the controller after which the output is held, s', True),
            hold_s=p.declare_float(self, 'timeout.hold_s', 0.5, 0.0, 10.0,
                                   'how long the output is held before the ramp-down, s', True),
            ramp_down_s=p.declare_float(self, 'timeout.ramp_down_s', 2.0, 0.05, 30.0,
                                        'duration of the ramp-down to zero, s', True))
        self.filter_config = FilterConfig(
            max_age_s=p.declare_float(self, 'command_max_age_s', 0.1, 0.001, 10.0,
                                      'commands stamped further than this from now are stale, s',
                                      read_only=True),
            max_sequence_step=p.declare_int(
                self, 'command_max_sequence_step', 100, 1, 100000,
                'a bigger sequence step within one source is refused (a forged or foreign '
                'command), commands', True))
        namespace = self.get_namespace()
        self.authority_config = AuthorityConfig(
            controller_node=fully_qualified(p.declare_string(
                self, 'authority.controller_node', 'controller',
                'the only node whose stim/command is obeyed (relative: in this namespace)',
                read_only=True), namespace),
            supervisor_node=fully_qualified(p.declare_string(
                self, 'authority.supervisor_node', 'supervisor',
                'the only node whose phase is followed (relative: in this namespace)',
                read_only=True), namespace),
            reaction=p.declare_string(
                self, 'authority.reaction', 'refuse',
                'another publisher of stim/command or phase: refuse (no rise, only the '
                'continuation of the stream) or fault (latch FAULT)', REACTIONS, True),
            lockstep=bool(self.get_parameter('use_sim_time').value))
        self.clock_stall_s = p.declare_float(
            self, 'clock_stall_s', 0.5, 0.05, 10.0,
            'wall time without node-clock progress after which the envelope runs on wall time, s',
            read_only=True)
        self.density_warning = p.declare_float(
            self, 'current_density_warning_ma_cm2', 2.0, 0.1, 100.0,
            'warn above this rms current density (IEC 60601-2-10: 2 mA/cm^2)', read_only=True)
        self.link_config = LinkConfig(
            protocol=self.protocol,
            active_channels=[c for c, m in enumerate(self.muscles) if m != NO_MUSCLE],
            frequency_hz=self.frequency_hz,
            ack_timeout_s=p.declare_float(self, 'link.ack_timeout_s', 0.2, 0.01, 5.0,
                                          'an ack later than this is missing, s', True),
            max_consecutive_errors=p.declare_int(
                self, 'link.max_consecutive_errors', 3, 1, 100,
                'missing/refused/corrupt answers in a row that make a fault', True),
            keepalive_s=p.declare_float(self, 'link.keepalive_s', 0.3, 0.05, 1.0,
                                        'nothing written for this long: the output again '
                                        '(ScienceMode2 stopped: Watchdog), < 1.2 s, s', True),
            stop_retry_s=p.declare_float(self, 'link.stop_retry_s', 0.1, 0.01, 1.0,
                                         'an unconfirmed Stop is written again this often, s',
                                         True),
            backoff_initial_s=p.declare_float(self, 'link.reconnect_backoff_initial_s', 0.25,
                                              0.01, 10.0, 'first reconnect delay, s', True),
            backoff_max_s=p.declare_float(self, 'link.reconnect_backoff_max_s', 4.0, 0.01, 60.0,
                                          'longest reconnect delay (doubling), s', True))
        parameter_checks.check_watchdog(self.protocol, self.link_config.keepalive_s,
                                        self.update_period_s)
        if self.link_config.backoff_max_s < self.link_config.backoff_initial_s:
            raise p.ParameterError('link.reconnect_backoff_max_s',
                                   f'{self.link_config.backoff_max_s} is below '
                                   'link.reconnect_backoff_initial_s '
                                   f'({self.link_config.backoff_initial_s})')
        try:
            make_protocol(self.protocol, self.link_config.active_channels,
                          self.frequency_hz)   # checks t1/t2 of the frequency and channels
        except (sciencemode1.ScienceMode1Error, sciencemode2.ScienceMode2Error) as error:
            raise p.ParameterError('frequency_hz', str(error)) from error
        envelope = self.envelope_config
        self.guardian_config = GuardianConfig(
            link=self.link_config, port=self.port,
            command_timeout_s=envelope.command_timeout_s, hold_s=envelope.hold_s,
            ramp_down_s=envelope.ramp_down_s, min_pulse_width_us=device.min_pulse_width_us,
            heartbeat_timeout_s=p.declare_float(
                self, 'guardian.heartbeat_timeout_s', 0.2, 0.1, 1.0,
                'silence of this node after which the device I/O process checks whether it is '
                'stopped, s', True),
            orphan_ramp_s=p.declare_float(
                self, 'guardian.orphan_ramp_s', 0.4, 0.0, 2.0,
                'ramp to zero, then Stop, when this node is stopped or gone, s', True),
            realtime_priority=p.declare_int(
                self, 'guardian.realtime_priority', 0, 0, 99,
                'SCHED_FIFO priority of the device I/O process (0: normal scheduling; needs '
                'CAP_SYS_NICE or an rtprio limit)', True))

    # --- lifecycle ----------------------------------------------------------------------------

    def _now(self) -> float:
        """
        Return the envelope's time: the steady clock live, the node clock in lockstep.

        Live (use_sim_time false) nothing the node clock does (a system clock step, a /clock)
        moves the rise bound or the timeouts; in lockstep the node clock is the truth while it
        advances (``EnvelopeClock``), so a lockstep graph is deterministic.
        """
        if not self.lockstep:
            return time.monotonic()
        return self._envelope_clock.now(self.get_clock().now().nanoseconds * 1e-9,
                                        time.monotonic())

    def _guard_change_state(self) -> None:
        """
        Refuse a lifecycle transition that is not valid in the current state, and keep running.

        rclpy's change_state service raises (and the node exits) for a transition id the current
        state does not have, e.g. ``configure`` while active.
        """
        service = self._service_change_state   # created by rclpy's lifecycle node
        change_state = service.callback

        def guarded(request: ChangeState.Request,
                    response: ChangeState.Response) -> ChangeState.Response:
            state_id, state = self._state_machine.current_state
            transition = request.transition
            valid = {t[0]: t[1] for t in self._state_machine.available_transitions}
            if not transition.label and transition.id not in valid:
                self.get_logger().warning(
                    f'lifecycle transition {transition.id} refused: not valid in state '
                    f"'{state}' (valid: {', '.join(f'{i} {n}' for i, n in valid.items())})")
                response.success = False
                return response
            try:
                return change_state(request, response)
            except rclpy_implementation.RCLError as error:
                self.get_logger().error(f'lifecycle transition {transition.id or ""}'
                                        f'{transition.label} in state {state} failed: {error}')
                response.success = False
                return response

        service.callback = guarded

    def _lifecycle_state(self) -> str:
        return self._state_machine.current_state[1]

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Start the device I/O process (it opens, and reopens, the port) and the envelope."""
        self.io = GuardianProcess(self.guardian_config, self.link_config.backoff_initial_s,
                                  self.link_config.backoff_max_s, self.get_logger().error)
        self.io.start()
        envelope = SafetyEnvelope(self.envelope_config)
        if self._latch is not None:
            # A latch outlives cleanup and configure: only stimulator/rearm clears it.
            state, reason = self._latch
            (envelope.emergency_stop if state == EnvelopeState.ESTOP else envelope.fault)(reason)
        self.core = StimulatorCore(envelope, self.io,
                                   CommandFilter(self.filter_config, by_stamp=self.lockstep),
                                   self.frequency_hz, self.area, self.density_warning,
                                   self.authority, lockstep=self.lockstep)
        if self._phase is not None:
            self.core.set_phase(self._now(), self._phase, self._phase_stamp_s)
        self.get_logger().info(f'configured: {self.protocol} on {self.port} '
                               f'(device I/O process {self.io.process.pid})')
        if not os.path.exists(self.port):
            # Said now: the device I/O process needs a moment to start and try the port itself.
            self.get_logger().error(f'device port {self.port} does not exist: check `port` '
                                    '(the device I/O process keeps retrying)')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Arm the envelope and start the channel list at zero (only with the link up)."""
        ok, message = self.core.activate(self._now())
        if not ok:
            self.get_logger().warning(f'activation refused: {message}')
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(f'active: {message}')
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Stop output and disarm."""
        self.core.deactivate(self._now())
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Stop the device I/O process (Stop, port closed)."""
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """Stop output and the device I/O process."""
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def _close(self) -> None:
        if self.core is not None:
            state = self.core.envelope.state
            self._latch = ((state, self.core.envelope.reason)
                           if state in (EnvelopeState.ESTOP, EnvelopeState.FAULT) else None)
            self.core.deactivate(self._now())
            self.core = None
        if self.io is not None:
            self.io.close()
            self.io = None

    def destroy_node(self) -> None:
        """Stop output and the device I/O process before the node goes."""
        self._close()
        super().destroy_node()

    # --- callbacks ----------------------------------------------------------------------------

    def _watch_graph(self, now_s: float, commands_only: bool = False) -> None:
        """
        Give the authority the publishers of stim/command (and phase).

        The subscription's matched count is cheap (1 us) and moves before a new publisher's
        first message is delivered; the graph's list (0.5 ms on a loaded machine) is read when
        that count changed, and every GRAPH_READ_PERIOD_S on the timer.
        """
        watches = [(self.authority.commands, self._command_sub)]
        if not commands_only:
            watches.append((self.authority.phases, self._phase_sub))
        full = not commands_only and now_s - self._graph_read_s >= GRAPH_READ_PERIOD_S
        if full:
            self._graph_read_s = now_s
        for watch, subscription in watches:
            matched = subscription.get_publisher_count()
            endpoints = watch.endpoints
            if full or matched != watch.matched:
                endpoints = [Endpoint(fully_qualified(e.node_name, e.node_namespace),
                                      bytes(e.endpoint_gid).hex())
                             for e in self.get_publishers_info_by_topic(subscription.topic_name)]
            watch.update(now_s, endpoints, matched)

    def _subscribe_phase(self) -> None:
        # The supervisor's liveliness contract (docs/contracts.md): a phase publisher that does
        # not offer it is not heard.
        self._phase_sub = self.create_subscription(
            Phase, 'phase', self._on_phase, PHASE_QOS,
            event_callbacks=SubscriptionEventCallbacks(
                liveliness=self._on_liveliness, incompatible_qos=self._on_incompatible_phase,
                use_default_callbacks=False))

    def _retake_phase(self) -> None:
        """
        Read the latched phase again once the phase publishers are no longer contested.

        The phase is latched and sent on transitions only: a refused one (a publisher whose name
        the rmw had not learnt yet at start-up, a stray, a restarted supervisor beside the
        endpoints of a crashed one) would otherwise be lost. A second, short-lived subscription
        (LATCHED_QOS: no liveliness lease) receives the latched phase again, now from the sole
        publisher, and is destroyed after its first message. Not the liveliness subscription
        itself: Fast DDS keeps the liveliness of remote writers per participant, and a
        subscription re-created in this participant never hears a writer the participant
        already knows alive (its alive_count stays 0), so the supervisor would never be seen
        alive again and nothing could rise (measured: docs/contracts.md, "Command authority").
        """
        if self._retake_sub is not None and self._retake_done:
            self.destroy_subscription(self._retake_sub)
            self._retake_sub = None
        if self._phase_refused and self._retake_sub is None and self.authority.phases.sole() \
                and not self.authority.phases.contested():
            self._phase_refused = False
            self._retake_done = False
            self._retake_sub = self.create_subscription(Phase, 'phase', self._on_retaken_phase,
                                                        LATCHED_QOS)

    def _on_retaken_phase(self, msg: Phase) -> None:
        if self._retake_done or self._retake_sub is None:
            return
        self._retake_done = True          # destroyed on the next tick
        if self._retake_sub.get_publisher_count() != 1:
            # Another publisher (this subscription also hears one without the liveliness
            # contract): not taken; taken again once the supervisor publishes alone.
            self._phase_refused = True
            return
        self._on_phase(msg)

    def _on_liveliness(self, info: QoSLivelinessChangedInfo) -> None:
        was_alive = self.authority.supervisor_alive
        self.authority.on_liveliness(info.alive_count)
        if was_alive and not self.authority.supervisor_alive:
            self.get_logger().error("the supervisor's liveliness lapsed: "
                                    + ('reported only (lockstep)' if self.lockstep else
                                       'the output may not rise until it is back'))
        elif self.authority.supervisor_alive and not was_alive:
            self.get_logger().info('the supervisor is alive')
        self._on_alarm_change()

    def _on_incompatible_phase(self, info: object) -> None:
        self.incompatible_phase_publishers += 1
        self.get_logger().error('a publisher of phase without the liveliness contract '
                                '(fes_common.qos.PHASE_QOS) is not heard')

    def _on_alarm_change(self) -> None:
        """Publish /diagnostics and stim/state at once when the authority alarm changes."""
        alarm = self.authority.alarm()
        if alarm != self._last_alarm:
            if alarm:
                self.get_logger().error(f'command authority: {alarm}')
            self._last_alarm = alarm
            if self.core is not None:
                self.core.judge_authority(self._now())
            self._publish_diagnostics()
            self._publish_state()

    def _on_phase(self, msg: Phase) -> None:
        # Kept while unconfigured too: the latched phase arrives once, maybe before configure.
        now, phase = self._now(), int(msg.phase)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self._watch_graph(time.monotonic())
        if self.core is None:
            followed = self.authority.phase_allowed(phase, (ESTOP, FAULT))
        else:
            followed = self.core.set_phase(now, phase, stamp)
        if followed:
            self._phase, self._phase_stamp_s = phase, stamp
            self.authority.on_supervisor_phase()
        else:
            self._phase_refused = True
        if self.core is not None:
            self._publish_state()

    def _on_command(self, msg: StimulationCommand) -> None:
        if self.core is None:
            return
        self._watch_graph(time.monotonic(), commands_only=True)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        clock_s = self.get_clock().now().nanoseconds * 1e-9
        self.core.command(self._now(), stamp, msg.source, int(msg.phase), int(msg.sequence),
                          list(msg.pulse_width_us), list(msg.current_ma), clock_s=clock_s)
        if self._answer_pub is not None:
            # After the answer went to the device I/O: this publish cannot delay it.
            width, current = self.core.last_answer
            answer = StimulationPulses()
            answer.header.stamp = msg.header.stamp
            answer.pulse_width_us = [float(w) for w in width]
            answer.current_ma = [float(c) for c in current]
            self._answer_pub.publish(answer)

    def _on_emergency_stop(self, request: Trigger.Request,
                           response: Trigger.Response) -> Trigger.Response:
        if self.core is None:
            response.success = True
            response.message = 'not configured: nothing to stop'
            return response
        start = time.monotonic()
        sent = self.core.emergency_stop(self._now(), 'emergency_stop service')
        # The guardian writes the Stop at once; wait a little for the device's confirmation
        # (the device I/O does not wait for this executor, so waiting here costs it nothing).
        while sent and time.monotonic() - start < ESTOP_CONFIRM_WAIT_S and \
                self.core.device_may_deliver():
            time.sleep(0.002)
        response.success = True
        if not sent:
            detail = 'the device I/O process is down (restarted with a Stop)'
        elif self.core.device_may_deliver():
            detail = (f'Stop sent, not confirmed by the device within '
                      f'{ESTOP_CONFIRM_WAIT_S * 1e3:.0f} ms: written again until it is')
        else:
            detail = f'Stop confirmed by the device in {(time.monotonic() - start) * 1e3:.0f} ms'
        response.message = f'emergency stop latched, {detail}'
        self.get_logger().warning(response.message)
        self._publish_state()
        return response

    def _on_rearm(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.core is None:
            response.success, response.message = False, 'not configured'
            return response
        response.success, response.message = self.core.rearm(self._now())
        if response.success:
            self._latch = None
        self.get_logger().info(f'rearm: {response.message}')
        self._publish_state()
        return response

    def _on_tick(self) -> None:
        if self.io is not None and self.io.restart_if_dead(time.monotonic()):
            self.get_logger().warning('device I/O process restarted (its first act is a Stop)')
        self._watch_graph(time.monotonic())
        self._retake_phase()
        if self.core is None:
            self._publish_state()
            return
        self._on_alarm_change()
        self.core.tick(self._now())
        if self.core.io.connected:
            self.io.reset_backoff()
        elif self.core.io.last_open_error:
            self.get_logger().error(
                f'device link down on {self.port}: {self.core.io.last_open_error}; retrying',
                throttle_duration_sec=LINK_DOWN_LOG_PERIOD_S)
        if self.autostart and self._lifecycle_state() == 'inactive' and self.core.io.connected:
            self.autostart = False
            self.trigger_activate()
        fault = self.core.envelope.reason if self.core.envelope.state >= 4 else ''
        if fault and fault != self._last_fault:
            self.get_logger().error(f'stimulation stopped: {fault}')
        self._last_fault = fault
        self._publish_state()

    # --- reporting ----------------------------------------------------------------------------

    def _publish_state(self) -> None:
        msg = StimulatorState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.protocol = self.protocol
        msg.port = self.port
        core = self.core
        if core is None:
            msg.device_state = StimulatorState.DEVICE_DISCONNECTED
            msg.envelope_state = StimulatorState.ENVELOPE_DISARMED
            msg.command_age_s = float('inf')
            self._state_pub.publish(msg)
            return
        envelope, report = core.envelope, core.report()   # one status for the whole message
        io = report.io
        now = self._now()
        msg.device_state = report.device_state
        msg.envelope_state = int(envelope.state)
        msg.armed = envelope.armed
        msg.pulse_width_us = report.pulse_width_us
        msg.current_ma = report.current_ma
        msg.output_confirmed = report.output_confirmed
        msg.unanswered_packets = io.unanswered
        msg.io_limited = io.limited
        msg.current_density_ma_cm2 = report.current_density_ma_cm2
        msg.last_command_source = core.last.source
        msg.last_command_phase = core.last.phase
        msg.last_command_sequence = core.last.sequence
        msg.command_age_s = core.command_age_s(now)
        msg.fault = envelope.reason if envelope.state >= 4 else ''
        msg.commands_received = core.commands_received
        msg.commands_rejected = core.commands_rejected
        msg.values_clamped = envelope.values_clamped
        msg.nonfinite_values = envelope.nonfinite_values
        counters = io.counters
        msg.crc_errors = counters.get('crc_errors', 0)
        msg.missing_acks = counters.get('missing_acks', 0)
        msg.device_errors = counters.get('device_errors', 0)
        msg.reconnects = counters.get('reconnects', 0)
        msg.packets_sent = counters.get('packets_sent', 0)
        msg.resends = counters.get('resends', 0)
        msg.authority_alarm = self.authority.alarm()
        msg.supervisor_alive = self.authority.supervisor_alive
        msg.output_may_rise = core.ceiling is None
        msg.foreign_publishers = (len(self.authority.commands.foreign()) +
                                  len(self.authority.phases.foreign()))
        msg.phases_refused = core.phases_refused
        self._state_pub.publish(msg)

    def _diagnostic_level(self) -> tuple:
        core = self.core
        if core is None:
            return 1, 'unconfigured'
        if core.envelope.state >= 4:
            return 2, core.envelope.reason
        alarm = self.authority.alarm()
        if alarm:
            lapse_only = self.lockstep and not self.authority.contested()
            return (1 if lapse_only else 2), alarm
        if not core.io.connected:
            return 2, f'device link down: {core.io.last_open_error or "connecting"}'
        warnings: List[int] = core.density_warnings()
        if warnings:
            channels = ', '.join(str(c + 1) for c in warnings)
            self.get_logger().warning(
                f'rms current density above {self.density_warning} mA/cm^2 on channel(s) '
                f'{channels}', throttle_duration_sec=5.0)
            return 1, f'current density above {self.density_warning} mA/cm^2 on {channels}'
        if core.io.limited:
            return 1, 'the device I/O process limits the output (this node is behind wall time)'
        if self._envelope_clock.stalled:
            return 1, 'node clock stalled: envelope on wall time'
        return 0, core.envelope.state.name.lower()

    def _publish_diagnostics(self) -> None:
        level, message = self._diagnostic_level()
        values = {}
        if self.core is not None:
            core, io = self.core, self.core.io
            values = {'lifecycle': self._lifecycle_state(),
                      'device_state': DEVICE_STATE_NAMES.get(core.device_state(), 'UNKNOWN'),
                      'envelope_state': core.envelope.state.name,
                      'output_confirmed': core.output_confirmed(),
                      'unanswered_packets': io.unanswered,
                      'io_limited': io.limited, 'io_orphaned': io.orphaned,
                      'io_process_starts': self.io.starts if self.io else 0,
                      'io_scheduler': io.scheduler,
                      'io_longest_wait_ms': f'{io.longest_wait_s * 1e3:.1f}',
                      'io_longest_work_ms': f'{io.longest_work_s * 1e3:.1f}',
                      'commands_received': core.commands_received,
                      'commands_rejected': core.commands_rejected,
                      'last_rejection': core.last_rejection,
                      'values_clamped': core.envelope.values_clamped,
                      'nonfinite_values': core.envelope.nonfinite_values,
                      'max_current_density_ma_cm2': f'{max(core.current_density()):.3f}',
                      'supervisor_alive': self.authority.supervisor_alive,
                      'supervisor_liveliness_lapses': self.authority.liveliness_lapses,
                      'output_may_rise': core.ceiling is None,
                      'command_publishers': len(self.authority.commands.endpoints),
                      'phase_publishers': len(self.authority.phases.endpoints),
                      'foreign_command_publishers_seen': self.authority.commands.foreign_seen,
                      'foreign_phase_publishers_seen': self.authority.phases.foreign_seen,
                      'incompatible_phase_publishers': self.incompatible_phase_publishers,
                      'phases_refused': core.phases_refused,
                      'phases_deferred': core.phases_deferred,
                      'deferred_phase': '' if core.deferred_phase is None
                      else core.deferred_phase}
            values.update(io.counters)
        self._diag_pub.publish(diagnostics.diagnostic_array(
            self.get_clock().now().to_msg(), 'stimulator', DIAGNOSTIC_LEVELS[level], message,
            values, hardware_id=f'{self.protocol}:{self.port}'))


def main(args: Optional[list] = None) -> None:
    """Run the stimulator node."""
    run_node(StimulatorNode, args)


if __name__ == '__main__':
    main()
