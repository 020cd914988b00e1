"""
The ``supervisor`` node: the phase of the sit-stand-sit task, latched on ``phase``.

Thin wrapper around fes_control.supervisor.state_machine.Supervisor. Inputs: ``joint_states`` (knee
thresholds, stale / NaN / out-of-range checks), ``sensors/health`` (flagged knee signals),
``stim/state`` (stimulator fault and e-stop latch), ``supervisor/request``
(fes_msgs/RequestTransition) and ``supervisor/emergency_stop`` (std_srvs/Trigger). The e-stop is
forwarded to the stimulator's ``emergency_stop`` service with call_async (retried on the tick
until the stimulator has acknowledged it); on reaching STANDING the sensor nodes' ``zero``
services are called (calibration). Callbacks never block.
"""

from typing import List, Optional

from fes_common.node_main import run_node
from fes_common.parameters import declare_bool, declare_float, declare_string
from fes_common.parameters import declare_string_list
from fes_common.qos import LATCHED_QOS, SENSOR_QOS
from fes_control.controller_node import declare_controller_parameters, declare_specs
from fes_control.controllers.factory import load_config
from fes_control.controllers.phases import ESTOP, FAULT, NAMES
from fes_control.supervisor.state_machine import ACTION_CALIBRATE, ACTION_ESTOP, KNEES
from fes_control.supervisor.state_machine import Supervisor, SUPERVISOR_SPECS, SupervisorConfig
from fes_msgs.msg import Phase, SensorHealth, StimulatorState
from fes_msgs.srv import RequestTransition
from rclpy.node import Node
from rclpy.task import Future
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
        cfg = load_config(values)
        self.machine = Supervisor(SupervisorConfig(
            sit_down=cfg.groups['sit_down'], fallback_ramp_down_s=cfg.fallback_ramp_down_s,
            calibrate_on_standing=declare_bool(
                self, 'calibrate_on_standing', True,
                'zero the goniometers on reaching STANDING (002 II.D)', read_only=True),
            monitored_signals=declare_string_list(
                self, 'monitored_signals', list(KNEES),
                'signals whose sensors/health flags are a sensor fault', read_only=True),
            **own))
        tick = declare_float(self, 'tick_period_s', 0.01, 0.001, 0.5,
                             'period of the stale-signal and ramp-end checks, s', read_only=True)
        estop_service = declare_string(self, 'estop_service', 'emergency_stop',
                                       "the stimulator's e-stop service", read_only=True)
        calibration = declare_string_list(self, 'calibration_services', ['goniometer/zero'],
                                          'services called on reaching STANDING', read_only=True)
        self.publisher = self.create_publisher(Phase, 'phase', LATCHED_QOS)
        self.estop_client = self.create_client(Trigger, estop_service)
        self.calibration_clients = [self.create_client(Trigger, name) for name in calibration]
        self.estop_pending = False
        self.estop_future: Optional[Future] = None
        self.published = 0
        self.initial_published = False
        self.create_subscription(JointState, 'joint_states', self.on_joint_states, SENSOR_QOS)
        self.create_subscription(SensorHealth, 'sensors/health', self.on_health, LATCHED_QOS)
        self.create_subscription(StimulatorState, 'stim/state', self.on_stimulator_state,
                                 LATCHED_QOS)
        self.create_service(RequestTransition, 'supervisor/request', self.on_request)
        self.create_service(Trigger, 'supervisor/emergency_stop', self.on_emergency_stop)
        self.create_timer(tick, self.on_tick)
        self.publish_phase()

    def now_s(self) -> float:
        """Return the node clock (sim time in lockstep) in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def publish_phase(self) -> None:
        """Publish every transition not yet published, in order (the last one stays latched)."""
        transitions = self.machine.transitions[self.published:]
        if not self.initial_published:
            self.initial_published = True
            msg = Phase(phase=self.machine.phase, previous_phase=self.machine.phase,
                        reason=self.machine.reason)
            msg.header.stamp = self.get_clock().now().to_msg()
            self.publisher.publish(msg)
        for item in transitions:
            msg = Phase(phase=item.phase, previous_phase=item.previous_phase, reason=item.reason)
            msg.header.stamp = self.get_clock().now().to_msg()
            self.publisher.publish(msg)
            text = f'{NAMES[item.previous_phase]} -> {NAMES[item.phase]}: {item.reason}'
            if item.phase in (FAULT, ESTOP):
                self.get_logger().error(text)
            else:
                self.get_logger().info(text)
        self.published = len(self.machine.transitions)
        self.carry_out(self.machine.drain_actions())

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
        """Feed the knee angles of one sample to the machine."""
        if not self.clock_started():
            return
        self.machine.on_joint_sample(self.now_s(), dict(zip(msg.name, msg.position)))
        self.publish_phase()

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

    def on_request(self, request: RequestTransition.Request,
                   response: RequestTransition.Response) -> RequestTransition.Response:
        """Handle a transition request."""
        accepted, phase, message = self.machine.request(self.now_s(), request.request)
        response.accepted, response.phase, response.message = accepted, phase, message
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
        """Check for stale knee signals, end the SitDown ramp, retry the e-stop forwarding."""
        if not self.clock_started():
            return
        self.machine.tick(self.now_s())
        self.publish_phase()
        self.forward_estop()


def main(args: Optional[list] = None) -> None:
    """Run the supervisor node."""
    run_node(SupervisorNode, args)


if __name__ == '__main__':
    main()
