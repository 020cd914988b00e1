"""
The real supervisor and controller executables, driven with synthetic joint_states.

A probe node plays the goniometer (joint_states at 100 Hz, knee angles set by the test), the
stimulator (its ``emergency_stop`` service and ``stim/state``) and the goniometer's ``zero``
service, and checks what the two nodes publish: the phase, and stim/command with the sample's
stamp. Fault rows of the README: e-stop while standing; goniometer stale while standing and
while sitting down (one graph for both).
"""

import math
import threading
from typing import Dict, Iterator, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from fes_common.qos import COMMAND_QOS, deep_history, LATCHED_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, ESTOP, FAULT, SITTING, STANDING
from fes_control.controllers.phases import STANDING_UP
from fes_msgs.msg import Phase, StimulationCommand, StimulatorState
from fes_msgs.srv import RequestTransition
import pytest
from rclpy.context import Context
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
TIMEOUT_S = 15.0


class Probe(Node):
    """Goniometer, stimulator services and observer, in one test node."""

    def __init__(self, context: Context) -> None:
        super().__init__('probe', context=context)
        self.lock = threading.Lock()
        self.knee_deg = 90.0
        self.knee_velocity_deg_s = 0.0
        self.publishing = True
        self.sim_stamp_ns: Optional[int] = None    # stamp samples on sim time from here
        self.clock: Optional[object] = None        # ... and publish /clock before each
        self.phases: List[Phase] = []
        self.commands: List[StimulationCommand] = []
        self.sample_stamps: List[int] = []
        self.estop_calls = 0
        self.zero_calls = 0
        self.joints = self.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.stim_state = self.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
        # Deep queues: under load a shallow reader would drop phases and commands it must see.
        self.create_subscription(Phase, 'phase', self.on_phase, deep_history(LATCHED_QOS))
        self.create_subscription(StimulationCommand, 'stim/command', self.on_command,
                                 deep_history(COMMAND_QOS))
        self.create_service(Trigger, 'emergency_stop', self.on_estop)
        self.create_service(Trigger, 'goniometer/zero', self.on_zero)
        self.request_client = self.create_client(RequestTransition, 'supervisor/request')
        self.estop_client = self.create_client(Trigger, 'supervisor/emergency_stop')
        self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        if not self.publishing:
            return
        msg = JointState(name=JOINTS)
        msg.header.stamp = self.get_clock().now().to_msg()
        if self.sim_stamp_ns is not None:
            self.sim_stamp_ns += 10_000_000
            msg.header.stamp = Time(nanoseconds=self.sim_stamp_ns).to_msg()
            if self.clock is not None:
                self.clock.publish(Clock(clock=msg.header.stamp))
        angle = math.radians(self.knee_deg)
        velocity = math.radians(self.knee_velocity_deg_s)
        msg.position = [0.0, angle, 0.0, 0.0, angle, 0.0]
        msg.velocity = [0.0, velocity, 0.0, 0.0, velocity, 0.0]
        with self.lock:
            self.sample_stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        self.joints.publish(msg)

    def on_phase(self, msg: Phase) -> None:
        with self.lock:
            self.phases.append(msg)

    def on_command(self, msg: StimulationCommand) -> None:
        with self.lock:
            self.commands.append(msg)

    def on_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.estop_calls += 1
        response.success = True
        return response

    def on_zero(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.zero_calls += 1
        response.success = True
        return response

    def phase(self) -> Optional[int]:
        with self.lock:
            return self.phases[-1].phase if self.phases else None

    def last_command(self) -> Optional[StimulationCommand]:
        with self.lock:
            return self.commands[-1] if self.commands else None

    def commands_since(self, count: int) -> List[StimulationCommand]:
        with self.lock:
            return list(self.commands[count:])

    def request(self, kind: int) -> RequestTransition.Response:
        future = self.request_client.call_async(RequestTransition.Request(request=kind))
        assert wait_for(future.done, TIMEOUT_S)
        return future.result()

    def trigger_estop(self) -> Trigger.Response:
        assert self.estop_client.wait_for_service(timeout_sec=TIMEOUT_S)
        future = self.estop_client.call_async(Trigger.Request())
        assert wait_for(future.done, TIMEOUT_S)
        return future.result()

    def report_stimulator(self, envelope_state: int, armed: bool) -> None:
        self.stim_state.publish(StimulatorState(
            device_state=StimulatorState.DEVICE_STIMULATING, envelope_state=envelope_state,
            armed=armed))


@pytest.fixture
def graph(rclpy_context: Context, ros_env: Dict[str, str], tmp_path) -> Iterator[Probe]:
    """Start the supervisor and controller executables and a probe; stop them afterwards."""
    probe = Probe(rclpy_context)
    params = ['-p', 'stand_up.left.ramp_time_s:=0.5', '-p', 'stand_up.right.ramp_time_s:=0.5',
              '-p', 'stand_up.left.gluteal_ramp_start_s:=0.2',
              '-p', 'stand_up.right.gluteal_ramp_start_s:=0.2',
              '-p', 'fallback_ramp_down_s:=1.0',
              # A loaded 2-core machine delays wall-clock samples: a wider stale window.
              '-p', 'supervisor:sensor_timeout_s:=1.0']
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_control', 'supervisor', ros_env, params,
                        str(tmp_path / 'supervisor.log')), \
            NodeProcess('fes_control', 'controller', ros_env, params,
                        str(tmp_path / 'controller.log')):
        assert probe.request_client.wait_for_service(timeout_sec=TIMEOUT_S)
        assert wait_for(lambda: probe.phase() == SITTING, TIMEOUT_S)
        assert wait_for(lambda: probe.last_command() is not None, TIMEOUT_S)
        probe.report_stimulator(StimulatorState.ENVELOPE_TRACKING, True)
        try:
            yield probe
        finally:
            probe.publishing = False
    probe.destroy_node()


def stand(probe: Probe) -> StimulationCommand:
    """Stand up: request, wait for the ramp, extend the knees, wait for the PID's commands."""
    response = probe.request(RequestTransition.Request.STAND_UP)
    assert response.accepted, response.message
    assert wait_for(lambda: probe.phase() == STANDING_UP, TIMEOUT_S)
    assert wait_for(lambda: probe.last_command().source == 'stand_up_ramp'
                    and probe.last_command().pulse_width_us[0] >= 319.0, TIMEOUT_S)
    probe.knee_deg = 4.0
    assert wait_for(lambda: probe.phase() == STANDING, TIMEOUT_S)
    assert wait_for(lambda: probe.last_command().source == 'pid', TIMEOUT_S)
    return probe.last_command()


def test_stand_calibrate_and_estop_with_rearm(graph: Probe) -> None:
    command = stand(graph)
    assert command.phase == STANDING
    assert wait_for(lambda: graph.zero_calls == 1, TIMEOUT_S)          # calibration on standing
    stamp = command.header.stamp.sec * 10**9 + command.header.stamp.nanosec
    assert stamp in graph.sample_stamps                                # stamped with its sample
    assert command.current_ma[0] == pytest.approx(110.0)
    # The PID took over bumpless from the end of the ramp (320 us) near its set point (5 deg).
    assert 300.0 <= command.pulse_width_us[0] <= 320.0
    # One sequence per source, incrementing by one per command.
    pid = [c.sequence for c in graph.commands_since(0) if c.source == 'pid']
    assert pid == list(range(pid[0], pid[0] + len(pid)))
    assert graph.trigger_estop().success
    assert wait_for(lambda: graph.phase() == ESTOP, TIMEOUT_S)
    assert wait_for(lambda: graph.estop_calls == 1, TIMEOUT_S)         # forwarded
    assert wait_for(lambda: graph.last_command().source == 'idle', TIMEOUT_S)
    count = len(graph.commands)
    assert wait_for(lambda: len(graph.commands_since(count)) >= 5, TIMEOUT_S)
    assert all(not any(c.pulse_width_us) and c.phase == ESTOP
               for c in graph.commands_since(count))
    graph.report_stimulator(StimulatorState.ENVELOPE_ESTOP, False)
    refused = graph.request(RequestTransition.Request.RESET)
    assert not refused.accepted and 're-arm' in refused.message
    assert not graph.request(RequestTransition.Request.STAND_UP).accepted
    graph.report_stimulator(StimulatorState.ENVELOPE_TRACKING, True)   # re-armed
    assert wait_for(lambda: graph.request(RequestTransition.Request.RESET).accepted, TIMEOUT_S)
    assert wait_for(lambda: graph.phase() == SITTING, TIMEOUT_S)


def test_goniometer_stale_while_standing_then_while_sitting_down(graph: Probe) -> None:
    """One graph for both rows: stale while standing (hold), then while sitting down (ramp)."""
    stand(graph)
    assert wait_for(lambda: len(graph.commands_since(0)) > 0, TIMEOUT_S)
    graph.publishing = False
    assert wait_for(lambda: graph.phase() == FAULT, TIMEOUT_S)
    assert graph.phases[-1].previous_phase == STANDING and 'stale' in graph.phases[-1].reason
    # (phase FAULT: the supervisor's fault, not a hold for a supervisor a loaded machine
    # stalled past its liveliness lease, which keeps the phase it was lost in.)
    assert wait_for(lambda: graph.last_command().source == 'fault_hold'
                    and graph.last_command().phase == FAULT, TIMEOUT_S)
    standing = [c for c in graph.commands if c.source == 'pid'][-1]
    count = len(graph.commands)
    assert wait_for(lambda: len(graph.commands_since(count)) >= 20, TIMEOUT_S)
    for held in graph.commands_since(count):       # open-loop, on the timer, no samples needed
        assert held.phase == FAULT
        assert list(held.pulse_width_us) == pytest.approx(list(standing.pulse_width_us))
    assert not graph.request(RequestTransition.Request.RESET).accepted
    response = graph.request(RequestTransition.Request.SIT_DOWN)
    assert response.accepted and 'open-loop' in response.message
    assert wait_for(lambda: graph.last_command().source == 'fault_ramp_down', TIMEOUT_S)
    assert wait_for(lambda: not any(graph.last_command().pulse_width_us), TIMEOUT_S)
    ramp = [c.pulse_width_us[0] for c in graph.commands
            if c.source == 'fault_ramp_down' and c.phase == FAULT]
    assert all(b <= a for a, b in zip(ramp, ramp[1:]))
    assert any(0.0 < value < standing.pulse_width_us[0] for value in ramp)  # a ramp, not a cut

    # Seated again (the signal back, RESET once the ramp is over); now stale while sitting down.
    graph.knee_deg = 90.0
    graph.publishing = True
    assert wait_for(lambda: graph.request(RequestTransition.Request.RESET).accepted, TIMEOUT_S)
    assert wait_for(lambda: graph.phase() == SITTING, TIMEOUT_S)
    stand(graph)
    assert graph.request(RequestTransition.Request.SIT_DOWN).accepted
    graph.knee_deg, graph.knee_velocity_deg_s = 45.0, 85.0     # ONZOFF ZONE, s = 0.5
    assert wait_for(lambda: graph.phase() == BUCKLE2, TIMEOUT_S)
    assert wait_for(lambda: graph.last_command().pulse_width_us[0] == pytest.approx(160.0),
                    TIMEOUT_S)
    assert graph.last_command().source == 'onzoff'
    # (A reader may miss BUCKLE1 on the latched, depth-1 phase: BUCKLE2 names it.)
    assert graph.phases[-1].phase == BUCKLE2 and graph.phases[-1].previous_phase == BUCKLE1
    count = len(graph.commands)
    graph.publishing = False
    assert wait_for(lambda: graph.phase() == FAULT, TIMEOUT_S)
    assert graph.phases[-1].previous_phase == BUCKLE2
    assert wait_for(lambda: not any(graph.last_command().pulse_width_us), TIMEOUT_S)
    ramp = [c.pulse_width_us for c in graph.commands_since(count)
            if c.source == 'fault_ramp_down' and c.phase == FAULT]
    assert ramp[0][0] == pytest.approx(160.0, abs=1.0) and ramp[0][1] == pytest.approx(125.0,
                                                                                       abs=1.0)
    assert all(b[0] <= a[0] for a, b in zip(ramp, ramp[1:]))
    assert sum(1 for c in ramp if 0.0 < c[0] < 160.0) >= 10      # a ramp of many steps


def test_bad_parameter_stops_the_controller_with_its_name(ros_env: Dict[str, str],
                                                          tmp_path) -> None:
    log = tmp_path / 'controller.log'
    node = NodeProcess('fes_control', 'controller', ros_env,
                       ['-p', 'onzoff.right.zone_width_deg_s:=500.0'], str(log))
    try:
        node.process.wait(timeout=TIMEOUT_S)
    finally:
        code = node.stop()
    assert code != 0
    assert 'onzoff.right.zone_width_deg_s' in log.read_text()


def test_supervisor_on_sim_time_waits_for_the_clock(rclpy_context: Context,
                                                    ros_env: Dict[str, str], tmp_path) -> None:
    """Samples before the first /clock are not timed at zero (no false stale fault later)."""
    probe = Probe(rclpy_context)
    probe.sim_stamp_ns = 100 * 10**9           # samples on sim time, /clock not yet running
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_control', 'supervisor', ros_env,
                        ['-p', 'use_sim_time:=true', '-p', 'sensor_timeout_s:=0.5'],
                        str(tmp_path / 'supervisor.log')):
        assert probe.request_client.wait_for_service(timeout_sec=TIMEOUT_S)
        assert wait_for(lambda: probe.phase() == SITTING, TIMEOUT_S)
        refused = probe.request(RequestTransition.Request.STAND_UP)
        assert not refused.accepted and 'no knee sample' in refused.message
        probe.clock = probe.create_publisher(Clock, '/clock', 10)
        # Sim time now runs with the samples: they count, and none is stale.
        assert wait_for(lambda: probe.request(RequestTransition.Request.STAND_UP).accepted,
                        TIMEOUT_S)
        assert wait_for(lambda: probe.phase() == STANDING_UP, TIMEOUT_S)
        probe.publishing = False
    probe.destroy_node()


class PhaseWithoutLiveliness(Node):
    """A phase publisher without the supervisor's liveliness contract, and a diagnostics reader."""

    def __init__(self, context: Context) -> None:
        super().__init__('stray_phase', context=context)
        self.lock = threading.Lock()
        self.controller_values: List[Dict[str, str]] = []
        self.publisher = self.create_publisher(Phase, 'phase', LATCHED_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 10)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self.lock:
            self.controller_values += [{v.key: v.value for v in status.values}
                                       for status in msg.status if 'controller' in status.name]

    def counted(self) -> bool:
        with self.lock:
            return any(int(values.get('incompatible_phase_publishers', 0)) > 0
                       for values in self.controller_values)


def test_a_phase_publisher_without_the_liveliness_contract_is_reported(
        rclpy_context: Context, ros_env: Dict[str, str], tmp_path) -> None:
    # The controller keeps this one event handler of its phase subscription (fes_common.nodes
    # leaves out rclpy's defaults): the stray is not heard, and it is counted on /diagnostics.
    stray = PhaseWithoutLiveliness(rclpy_context)
    log = tmp_path / 'controller.log'
    with SpinningExecutor(rclpy_context, [stray]), \
            NodeProcess('fes_control', 'controller', ros_env, [], str(log)):
        stray.publisher.publish(Phase(phase=STANDING))
        assert wait_for(stray.counted, TIMEOUT_S), log.read_text()[-3000:]
    assert 'without the liveliness contract' in log.read_text()
