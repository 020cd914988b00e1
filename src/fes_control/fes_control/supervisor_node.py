"""
The ``supervisor`` node: the phase of the sit-stand-sit task, latched on ``phase``.

Thin wrapper around fes_control.supervisor.state_machine.Supervisor. Inputs: ``joint_states`` (knee
thresholds, stale / NaN / out-of-range checks, the timed transitions), ``sensors/health``
(flagged knee signals), ``stim/state`` (stimulator fault and e-stop latch), ``supervisor/request``
(fes_msgs/RequestTransition, at once or scheduled at a sample time) and
``supervisor/emergency_stop`` (std_srvs/Trigger). Outputs (docs/contracts.md):
- ``phase``: every transition, in order, stamped with the sample it was decided on (or the node
  clock for one decided between samples); its liveliness is asserted on a steady timer (DDS
  MANUAL_BY_TOPIC), so a dead or stalled supervisor is noticed within the lease;
- ``phase/per_sample``: the phase after each sample, stamped with the sample's stamp, which the
  controller orders its samples by in lockstep;
- ``/diagnostics``: phase, reason, alarms, faults and counters.
The e-stop is forwarded to the stimulator's ``emergency_stop`` service with call_async (retried
on the tick until acknowledged); on reaching STANDING the sensor nodes' ``zero`` services are
called (calibration). Callbacks never block.
"""

from typing import Dict, List, Optional

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray
from fes_common import diagnostics
from fes_common.contract import PHASE_LIVELINESS_ASSERT_S
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.parameters import declare_bool, declare_float, declare_string
from fes_common.parameters import declare_string_list
from fes_common.qos import LATCHED_QOS, PER_SAMPLE_PHASE_QOS, PHASE_QOS, SENSOR_QOS
from fes_control.controller_node import declare_controller_parameters, declare_specs
from fes_control.controller_node import stamp_ns, stamp_seconds
from fes_control.controllers.factory import load_config
from fes_control.controllers.phases import ESTOP, FAULT, NAMES
from fes_control.supervisor.state_machine import ACTION_CALIBRATE, ACTION_ESTOP, KNEES
from fes_control.supervisor.state_machine import REQUEST_NAMES, Supervisor, supervisor_config
from fes_control.supervisor.state_machine import SUPERVISOR_SPECS
from fes_msgs.msg import Phase, SensorHealth, StimulatorState
from fes_msgs.srv import RequestTransition
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger


class SupervisorNode(Node):
    """Publish the phase; serve transition requests and the e-stop."""

    def __init__(self) -> None:
        super().__init__('supervisor')
        # All of the controllers' file it is given (it uses the sit-down thresholds), so that a
        # misspelt name there is refused here too rather than mistaken for the controller's.
        values = declare_controller_parameters(self)
        own = declare_specs(self, {spec.name: spec for spec in SUPERVISOR_SPECS})
        self.machine = Supervisor(supervisor_config(
            load_config(values),
            calibrate_on_standing=declare_bool(
                self, 'calibrate_on_standing', True,
                'zero the goniometers on reaching STANDING (002 II.D)', read_only=True),
            monitored_signals=declare_string_list(
                self, 'monitored_signals', list(KNEES),
                'signals whose sensors/health flags are a sensor fault', read_only=True),
            **own))
        self.lockstep = bool(self.get_parameter('use_sim_time').value)
        tick = declare_float(self, 'tick_period_s', 0.01, 0.001, 0.5,
                             'period of the stale-signal check between samples, s',
                             read_only=True)
        estop_service = declare_string(self, 'estop_service', 'emergency_stop',
                                       "the stimulator's e-stop service", read_only=True)
        calibration = declare_string_list(self, 'calibration_services', ['goniometer/zero'],
                                          'services called on reaching STANDING', read_only=True)
        self.publisher = self.create_publisher(Phase, 'phase', PHASE_QOS)
        self.per_sample = self.create_publisher(Phase, 'phase/per_sample', PER_SAMPLE_PHASE_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.estop_client = self.create_client(Trigger, estop_service)
        self.calibration_clients = [self.create_client(Trigger, name) for name in calibration]
        self.estop_pending = False
        self.estop_future: Optional[Future] = None
        self.published = 0
        self.initial_published = False
        self.request_futures: Dict[int, Future] = {}
        self.last_sample_ns = 0
        self.counters = dict.fromkeys(('samples_ignored_before_clock', 'samples_in_future'), 0)
        self.create_subscription(JointState, 'joint_states', self.on_joint_states, SENSOR_QOS)
        self.create_subscription(SensorHealth, 'sensors/health', self.on_health, LATCHED_QOS)
        self.create_subscription(StimulatorState, 'stim/state', self.on_stimulator_state,
                                 LATCHED_QOS)
        # Scheduled requests wait for their sample: their own group keeps the rest running.
        self.create_service(RequestTransition, 'supervisor/request', self.on_request,
                            callback_group=ReentrantCallbackGroup())
        self.create_service(Trigger, 'supervisor/emergency_stop', self.on_emergency_stop)
        self.create_timer(tick, self.on_tick)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Liveliness and diagnostics are the link's business: wall time, whatever /clock does.
        self.create_timer(PHASE_LIVELINESS_ASSERT_S, self.publisher.assert_liveliness,
                          clock=steady)
        self.create_timer(diagnostics.PERIOD_S, self.publish_diagnostics, clock=steady)
        self.publish_phase()

    def now_s(self) -> float:
        """Return the node clock (sim time in lockstep) in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def publish_phase(self, stamp: Optional[TimeMsg] = None) -> None:
        """
        Publish every transition not yet published, in order (the last one stays latched).

        ``stamp`` is the sample the transitions were decided on; None: the node clock, but never
        before the last sample (in lockstep /clock may reach this node after the sample), so the
        stamps on ``phase`` never go back.
        """
        if stamp is None:
            now = self.get_clock().now()
            stamp = now.to_msg() if now.nanoseconds >= self.last_sample_ns else \
                Time(nanoseconds=self.last_sample_ns).to_msg()
        transitions = self.machine.transitions[self.published:]
        if not self.initial_published:
            self.initial_published = True
            msg = Phase(phase=self.machine.phase, previous_phase=self.machine.phase,
                        reason=self.machine.reason)
            msg.header.stamp = stamp
            self.publisher.publish(msg)
        for item in transitions:
            msg = Phase(phase=item.phase, previous_phase=item.previous_phase, reason=item.reason)
            msg.header.stamp = stamp
            self.publisher.publish(msg)
            text = f'{NAMES[item.previous_phase]} -> {NAMES[item.phase]}: {item.reason}'
            if item.phase in (FAULT, ESTOP) or item.reason.startswith('stand-up timeout'):
                self.get_logger().error(text)
            else:
                self.get_logger().info(text)
        self.published = len(self.machine.transitions)
        self.carry_out(self.machine.drain_actions())
        self.answer_scheduled()
        if transitions:
            self.publish_diagnostics()

    def answer_scheduled(self) -> None:
        """Answer the scheduled requests the machine has applied."""
        for ticket in sorted(set(self.request_futures) & set(self.machine.outcomes)):
            self.request_futures.pop(ticket).set_result(self.machine.outcomes.pop(ticket))

    def carry_out(self, actions: List[str]) -> None:
        """Forward the e-stop and start the calibration, without blocking."""
        for action in actions:
            if action == ACTION_ESTOP:
                self.estop_pending = True
                self.forward_estop()
            elif action == ACTION_CALIBRATE:
                for client in self.calibration_clients:
                    if client.service_is_ready():
                        client.call_async(Trigger.Request())
                    else:
                        self.get_logger().warning(f'calibration: {client.srv_name} not available')

    def forward_estop(self) -> None:
        """Send the e-stop to the stimulator if it is not in flight already."""
        if not self.estop_pending or self.estop_future is not None:
            return
        if not self.estop_client.service_is_ready():
            self.get_logger().error(f'e-stop: {self.estop_client.srv_name} not available; '
                                    'retrying', throttle_duration_sec=1.0)
            return
        self.estop_future = self.estop_client.call_async(Trigger.Request())
        self.estop_future.add_done_callback(self.on_estop_done)

    def on_estop_done(self, future: Future) -> None:
        """Stop retrying once the stimulator acknowledged the e-stop."""
        self.estop_future = None
        result = future.result()
        if result is not None and result.success:
            self.estop_pending = False
            self.get_logger().info(f'e-stop forwarded: {result.message}')

    def clock_started(self) -> bool:
        """
        Return False while a sim-time clock has not received /clock yet (it reads zero).

        Samples and ticks before that would be timed at zero, and the first /clock would then
        look like a long silence of the goniometer.
        """
        return self.get_clock().now().nanoseconds > 0

    def on_joint_states(self, msg: JointState) -> None:
        """
        Run the machine on one sample and publish the phase after it.

        The machine's time for the sample: in lockstep its stamp (the node clock races with the
        samples there, the stamps do not); in real time its arrival on the node clock, as the
        stale check needs (a steady latency of a loaded machine is not a silent goniometer).
        """
        if not self.clock_started():
            self.counters['samples_ignored_before_clock'] += 1
            return
        stamp_s = stamp_seconds(msg.header.stamp)
        now_s = self.now_s()
        t_s = stamp_s if self.lockstep else now_s
        lead_s = stamp_s - now_s
        problem = None
        if lead_s > self.machine.cfg.sensor_timeout_s:
            # A sample from the future would hide every later one (and a stale signal).
            self.counters['samples_in_future'] += 1
            problem = f'sample stamped {lead_s:.3f} s ahead of the clock'
        processed = self.machine.counters['samples']
        self.machine.sample(t_s, dict(zip(msg.name, msg.position)), problem)
        if self.machine.counters['samples'] > processed:
            self.last_sample_ns = max(self.last_sample_ns, stamp_ns(msg.header.stamp))
        self.publish_phase(msg.header.stamp)
        if self.machine.counters['samples'] > processed:
            verdict = Phase(phase=self.machine.phase, previous_phase=self.machine.previous_phase)
            verdict.header.stamp = msg.header.stamp
            self.per_sample.publish(verdict)

    def on_health(self, msg: SensorHealth) -> None:
        """Feed the flagged signals of one sensor node to the machine."""
        flagged = [signal.name for signal in msg.signals if signal.flags != 0]
        self.machine.on_sensor_health(self.now_s(), msg.sensor, flagged)
        self.publish_phase()

    def on_stimulator_state(self, msg: StimulatorState) -> None:
        """Feed the stimulator's fault, e-stop latch and armed flag to the machine."""
        fault = None
        if msg.device_state == StimulatorState.DEVICE_FAULT \
                or msg.envelope_state == StimulatorState.ENVELOPE_FAULT:
            fault = msg.fault or 'stimulator fault'
        estop = msg.envelope_state == StimulatorState.ENVELOPE_ESTOP
        self.machine.on_stimulator_state(self.now_s(), fault, estop, msg.armed)
        self.publish_phase()

    async def on_request(self, request: RequestTransition.Request,
                         response: RequestTransition.Response) -> RequestTransition.Response:
        """Handle a transition request: at once, or at its sample (answered once applied)."""
        at_ns = stamp_ns(request.apply_at)
        if at_ns == 0:
            outcome = self.machine.request(self.now_s(), request.request)
        else:
            ticket, refused = self.machine.schedule(self.now_s(), at_ns * 1e-9, request.request)
            if refused is not None:
                outcome = (False, self.machine.phase, refused)
            else:
                future = Future()
                self.request_futures[ticket] = future
                self.get_logger().info(f'{REQUEST_NAMES.get(request.request, request.request)} '
                                       f'scheduled for t = {at_ns * 1e-9:.3f} s')
                self.publish_diagnostics()      # the schedule is visible at once
                outcome = await future
        response.accepted, response.phase, response.message = outcome
        self.publish_phase()
        return response

    def on_emergency_stop(self, request: Trigger.Request,
                          response: Trigger.Response) -> Trigger.Response:
        """Enter ESTOP and forward the e-stop to the stimulator."""
        self.machine.emergency_stop(self.now_s())
        self.publish_phase()
        response.success = True
        response.message = 'ESTOP; forwarded to the stimulator' if not self.estop_pending \
            else 'ESTOP; forwarding to the stimulator'
        return response

    def on_tick(self) -> None:
        """Between samples: stale knee signals, overdue requests, the e-stop forwarding."""
        if not self.clock_started():
            return
        self.machine.watchdog(self.now_s())
        self.publish_phase()
        self.forward_estop()

    def publish_diagnostics(self) -> None:
        """Publish the phase, why, the faults and the counters on /diagnostics."""
        machine = self.machine
        faults = machine.faults
        if machine.phase in (FAULT, ESTOP):
            level = diagnostics.ERROR
        elif machine.alarms or machine.sensor_fault:
            level = diagnostics.WARN
        else:
            level = diagnostics.OK
        values = {
            'phase': NAMES[machine.phase], 'previous_phase': NAMES[machine.previous_phase],
            'reason': machine.reason, 'sensor_fault': machine.sensor_fault or '',
            'stimulator_fault': faults.stimulator_fault or '',
            'stimulator_estop': faults.stimulator_estop,
            'stimulator_armed': faults.stimulator_armed,
            'holding_standing_pattern': machine.holding_standing,
            'estop_forwarding': self.estop_pending, 'alarms': len(machine.alarms),
            'last_alarm': machine.alarms[-1] if machine.alarms else '',
            'scheduled_requests': len(machine.scheduled), 'last_refusal': machine.last_refusal,
            **machine.counters, **self.counters}
        self.diagnostics.publish(diagnostics.diagnostic_array(
            self.get_clock().now().to_msg(), f'{self.get_fully_qualified_name()}: phase', level,
            f'{NAMES[machine.phase]}: {machine.reason}', values))


def main(args: Optional[list] = None) -> None:
    """Run the supervisor node."""
    run_node(SupervisorNode, args)


if __name__ == '__main__':
    main()
