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

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from fes_common import parameters as p
from fes_common.contract import (DEFAULT_CHANNEL_MUSCLES, DEVICE_LIMITS, MUSCLE_GROUPS,
                                 NO_MUSCLE, NUM_CHANNELS, PROTOCOLS, SCIENCEMODE2, SIDES)
from fes_common.node_main import run_node
from fes_common.qos import COMMAND_QOS, DELIVERY_QOS, LATCHED_QOS
from fes_msgs.msg import Phase, StimulationCommand, StimulationPulses, StimulatorState
from fes_stimulator import sciencemode1, sciencemode2
from fes_stimulator.envelope import EnvelopeConfig, SafetyEnvelope
from fes_stimulator.guardian import GuardianConfig
from fes_stimulator.guardian_client import GuardianProcess
from fes_stimulator.link import LinkConfig
from fes_stimulator.protocols import make_protocol
from fes_stimulator.stimulator_core import (CommandFilter, EnvelopeClock, FilterConfig,
                                            StimulatorCore)
from lifecycle_msgs.srv import ChangeState
import rclpy.clock
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.lifecycle import Node, State, TransitionCallbackReturn
from std_srvs.srv import Trigger

DIAGNOSTIC_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR}
ESTOP_CONFIRM_WAIT_S = 0.2    # the emergency_stop service waits this long for the device's answer
# While the device link is down, at most one error line per this many seconds (chosen): a wrong
# port is said at once and again while it lasts, not only on /diagnostics.
LINK_DOWN_LOG_PERIOD_S = 5.0


def check_muscle(name: str, index: int) -> None:
    """Raise ParameterError unless ``name`` is 'none' or <group>_<side>."""
    group, _, side = name.rpartition('_')
    if name != NO_MUSCLE and (group not in MUSCLE_GROUPS or side not in SIDES):
        raise p.ParameterError('channel_muscles', f"element {index} '{name}' is not "
                               f"'{NO_MUSCLE}' or "
                               f'<{"|".join(MUSCLE_GROUPS)}>_<{"|".join(SIDES)}>')


class StimulatorNode(Node):
    """Lifecycle driver node of the RehaStim with its safety envelope."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('stimulator', **kwargs)
        self._declare_parameters()
        self._steady = rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME)
        self._envelope_clock = EnvelopeClock(self.clock_stall_s)
        self.core: Optional[StimulatorCore] = None
        self.io: Optional[GuardianProcess] = None
        self._phase: Optional[int] = None
        self._last_fault = ''
        self._phase_stamp_s = 0.0
        # Lockstep (use_sim_time): commands are judged by the phase in force at their stamp,
        # only a command's answer moves the output up, and each answer is announced on
        # stim/answer, so that the plant integrates each period with the delivery of its answer.
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        self._guard_change_state()
        self._state_pub = self.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._answer_pub = self.create_publisher(StimulationPulses, 'stim/answer',
                                                 DELIVERY_QOS) if self.lockstep else None
        # The phase first: a transition and a command ready at once are taken in this order
        # (the executor takes ready subscriptions in the order they were created).
        self.create_subscription(Phase, 'phase', self._on_phase, LATCHED_QOS)
        self.create_subscription(StimulationCommand, 'stim/command', self._on_command,
                                 COMMAND_QOS)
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
        self.diagnostics_period_s = p.declare_float(self, 'diagnostics_period_s', 1.0, 0.1,
                                                    10.0, '/diagnostics period, s', True)
        self.envelope_config = EnvelopeConfig(
            max_pulse_width_us=[w if m != NO_MUSCLE else 0.0
                                for w, m in zip(self.max_width, self.muscles)],
            max_current_ma=[c if m != NO_MUSCLE else 0.0
                            for c, m in zip(self.max_current, self.muscles)],
            device=device,
            rise_pulse_width_us_s=p.declare_float(
                self, 'envelope.max_rise_pulse_width_us_s', 2000.0, 1.0, 100000.0,
                'bound on the rate of increase of pulse width, us/s', True),
            rise_current_ma_s=p.declare_float(
                self, 'envelope.max_rise_current_ma_s', 500.0, 1.0, 100000.0,
                'bound on the rate of increase of current, mA/s', True),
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
                                      read_only=True))
        self.clock_stall_s = p.declare_float(
            self, 'clock_stall_s', 0.5, 0.05, 10.0,
            'wall time without node-clock progress after which the envelope runs on wall time, s',
            read_only=True)
        self.density_warning = p.declare_float(
            self, 'current_density_warning_ma_cm2', 2.0, 0.1, 100.0,
            'warn above this rms current density (issue 3: 2 mA/cm^2)', read_only=True)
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
        self.core = StimulatorCore(SafetyEnvelope(self.envelope_config), self.io,
                                   CommandFilter(self.filter_config, by_stamp=self.lockstep),
                                   self.frequency_hz, self.area, self.density_warning,
                                   lockstep=self.lockstep)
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
        self.get_logger().info('active: stimulation armed')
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

    def _on_phase(self, msg: Phase) -> None:
        # Kept while unconfigured too: the latched phase arrives once, maybe before configure.
        self._phase = int(msg.phase)
        self._phase_stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if self.core is not None:
            self.core.set_phase(self._now(), self._phase, self._phase_stamp_s)
            self._publish_state()

    def _on_command(self, msg: StimulationCommand) -> None:
        if self.core is None:
            return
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
        self.get_logger().info(f'rearm: {response.message}')
        self._publish_state()
        return response

    def _on_tick(self) -> None:
        if self.io is not None and self.io.restart_if_dead(time.monotonic()):
            self.get_logger().warning('device I/O process restarted (its first act is a Stop)')
        if self.core is None:
            self._publish_state()
            return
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
        self._state_pub.publish(msg)

    def _diagnostic_level(self) -> tuple:
        core = self.core
        if core is None:
            return 1, 'unconfigured'
        if core.envelope.state >= 4:
            return 2, core.envelope.reason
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
        status = DiagnosticStatus(level=DIAGNOSTIC_LEVELS[level], name='stimulator',
                                  message=message, hardware_id=f'{self.protocol}:{self.port}')
        if self.core is not None:
            core, io = self.core, self.core.io
            values = {'lifecycle': self._lifecycle_state(),
                      'device_state': core.device_state(),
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
                      'max_current_density_ma_cm2': f'{max(core.current_density()):.3f}'}
            values.update(io.counters)
            status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(array)


def main(args: Optional[list] = None) -> None:
    """Run the stimulator node."""
    run_node(StimulatorNode, args)


if __name__ == '__main__':
    main()
