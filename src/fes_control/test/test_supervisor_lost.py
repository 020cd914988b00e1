"""
The supervisor stalled, killed and restarted under the real controller executable.

A probe plays the goniometer (joint_states at 100 Hz on wall time), the stimulator (stim/state,
its e-stop service) and the operator, and records stim/command and the controller's
/diagnostics with their arrival times. The supervisor's liveliness on ``phase`` is the only way
the controller can learn that it is gone: the controller must raise its alarm and run the
reaction of docs/contracts.md on its output, in each phase tried here (the pure tests of
test_supervisor_follower.py take every phase):
- SITTING: alarm, zero; a new supervisor is followed at once;
- STANDING, stalled (SIGSTOP) and resumed: the standing pattern is held, then the standing
  controller runs again;
- STANDING, killed, a new supervisor started (it says SITTING): the pattern is held for
  ``supervisor_lost_hold_s`` whatever the new supervisor says, then ramps to zero, then the new
  supervisor is followed;
- BUCKLE2, killed: every channel ramps from the sit-down controller's levels to zero.
"""

import math
import os
import signal
import threading
import time
from typing import Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from fes_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_control.controllers.phases import BUCKLE2, STANDING
from fes_msgs.msg import Phase, StimulationCommand, StimulatorState
from fes_msgs.srv import RequestTransition
import pytest
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
TIMEOUT_S = 20.0
HOLD_S = 1.0
RAMP_S = 1.0
# The alarm must come from the liveliness lease (0.3 s), not from DDS discovery noticing a dead
# participant (tens of seconds); the figures are measured by `./fes bench supervisor_loss`.
ALARM_BOUND_S = 1.5
PARAMS = ['-p', 'stand_up.left.ramp_time_s:=0.5', '-p', 'stand_up.right.ramp_time_s:=0.5',
          '-p', 'stand_up.left.gluteal_ramp_start_s:=0.2',
          '-p', 'stand_up.right.gluteal_ramp_start_s:=0.2',
          '-p', f'fallback_ramp_down_s:={RAMP_S}', '-p', f'supervisor_lost_hold_s:={HOLD_S}',
          # A loaded 2-core machine delays wall-clock samples: a wider stale window.
          '-p', 'sensor_timeout_s:=1.0']


def deep(qos: QoSProfile) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=qos.reliability,
                      durability=qos.durability)


class Probe(Node):
    """Goniometer, stimulator stand-in and operator; records commands and alarms."""

    def __init__(self, context: Context) -> None:
        super().__init__('probe', context=context)
        self.lock = threading.Lock()
        self.knee_deg = 90.0
        self.knee_velocity_deg_s = 0.0
        self.phase: Optional[int] = None
        self.commands: List[Tuple[float, StimulationCommand]] = []
        self.alarms: List[Tuple[float, str]] = []     # controller ERROR statuses
        self.joints = self.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.stim_state = self.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
        self.create_subscription(StimulationCommand, 'stim/command', self.on_command,
                                 deep(COMMAND_QOS))
        self.create_subscription(Phase, 'phase', self.on_phase, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 100)
        self.create_service(Trigger, 'emergency_stop', self.on_estop)
        self.request_client = self.create_client(RequestTransition, 'supervisor/request')
        self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        msg = JointState(name=JOINTS)
        msg.header.stamp = self.get_clock().now().to_msg()
        angle, velocity = math.radians(self.knee_deg), math.radians(self.knee_velocity_deg_s)
        msg.position = [0.0, angle, 0.0, 0.0, angle, 0.0]
        msg.velocity = [0.0, velocity, 0.0, 0.0, velocity, 0.0]
        self.joints.publish(msg)

    def on_command(self, msg: StimulationCommand) -> None:
        with self.lock:
            self.commands.append((time.monotonic(), msg))

    def on_phase(self, msg: Phase) -> None:
        self.phase = msg.phase

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith('controller: output') \
                    and status.level == DiagnosticStatus.ERROR:
                with self.lock:
                    self.alarms.append((time.monotonic(), status.message))

    def on_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = True
        return response

    def report_armed(self) -> None:
        self.stim_state.publish(StimulatorState(
            device_state=StimulatorState.DEVICE_STIMULATING,
            envelope_state=StimulatorState.ENVELOPE_TRACKING, armed=True))

    def since(self, t: float) -> List[StimulationCommand]:
        with self.lock:
            return [msg for when, msg in self.commands if when >= t]

    def first_since(self, t: float, source: str) -> Optional[float]:
        with self.lock:
            return next((when for when, msg in self.commands if when >= t and
                         msg.source == source), None)

    def alarm_since(self, t: float) -> Optional[Tuple[float, str]]:
        with self.lock:
            return next(((when, text) for when, text in self.alarms if when >= t), None)

    def last(self) -> StimulationCommand:
        with self.lock:
            return self.commands[-1][1]

    def request(self, kind: int) -> RequestTransition.Response:
        """Ask until answered: a request sent before a new supervisor is matched is lost."""
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:
            assert self.request_client.wait_for_service(timeout_sec=TIMEOUT_S)
            future = self.request_client.call_async(RequestTransition.Request(request=kind))
            if wait_for(future.done, 2.0):
                return future.result()
            self.request_client.remove_pending_request(future)
        raise AssertionError(f'no answer to request {kind}')


def start_supervisor(env: Dict[str, str], log_dir, index: int) -> NodeProcess:
    return NodeProcess('fes_control', 'supervisor', env, PARAMS,
                       str(log_dir / f'supervisor{index}.log'))


def following(probe: Probe, t: float, source: str) -> bool:
    """Return True once the controller's commands since ``t`` come from ``source``."""
    return any(c.source == source for c in probe.since(t)) and probe.last().source == source


def stand(probe: Probe) -> List[float]:
    """Stand up with the supervisor running; return the standing controller's pulse widths."""
    probe.knee_deg = 90.0
    assert wait_for(lambda: probe.request(RequestTransition.Request.STAND_UP).accepted,
                    TIMEOUT_S)
    assert wait_for(lambda: probe.last().source == 'stand_up_ramp'
                    and probe.last().pulse_width_us[0] >= 319.0, TIMEOUT_S)
    probe.knee_deg = 4.0
    assert wait_for(lambda: probe.phase == STANDING and probe.last().source == 'pid', TIMEOUT_S)
    return list(probe.last().pulse_width_us)


def lose(probe: Probe, process: NodeProcess, how: int) -> Tuple[float, float]:
    """Kill or stop the supervisor; return (when, alarm latency)."""
    lost_at = time.monotonic()
    os.kill(process.process.pid, how)
    assert wait_for(lambda: probe.alarm_since(lost_at) is not None, TIMEOUT_S)
    when, text = probe.alarm_since(lost_at)
    assert 'supervisor lost' in text, text
    return lost_at, when - lost_at


def test_losing_the_supervisor_in_each_phase(rclpy_context: Context, ros_env: Dict[str, str],
                                             tmp_path) -> None:
    probe = Probe(rclpy_context)
    latencies: Dict[str, float] = {}
    supervisors: List[NodeProcess] = []
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_control', 'controller', ros_env, PARAMS,
                        str(tmp_path / 'controller.log')):
        try:
            probe.report_armed()
            supervisors.append(start_supervisor(ros_env, tmp_path, 0))
            assert probe.request_client.wait_for_service(timeout_sec=TIMEOUT_S)
            assert wait_for(lambda: bool(probe.since(0.0)), TIMEOUT_S)
            time.sleep(1.0)                      # the controller has heard the supervisor

            # SITTING: alarm, zero; a new supervisor is followed at once.
            lost_at, latencies['SITTING'] = lose(probe, supervisors[-1], signal.SIGKILL)
            time.sleep(0.5)
            assert all(c.source == 'idle' and not any(c.pulse_width_us)
                       for c in probe.since(lost_at))
            supervisors.append(start_supervisor(ros_env, tmp_path, 1))

            # STANDING, stalled then resumed: held, then the standing controller again.
            standing = stand(probe)
            lost_at, latencies['STANDING stalled'] = lose(probe, supervisors[-1], signal.SIGSTOP)
            assert wait_for(lambda: probe.last().source == 'fault_hold', TIMEOUT_S)
            held = [c for c in probe.since(lost_at) if c.source == 'fault_hold']
            assert held and all(c.phase == STANDING for c in held)
            time.sleep(0.3)
            os.kill(supervisors[-1].process.pid, signal.SIGCONT)
            resumed_at = time.monotonic()
            assert wait_for(lambda: following(probe, resumed_at, 'pid'), TIMEOUT_S)
            stalled = [c for c in probe.since(lost_at) if c.source == 'fault_hold']
            assert all(list(c.pulse_width_us) == pytest.approx(list(held[0].pulse_width_us))
                       for c in stalled)

            # STANDING, killed and replaced: held for HOLD_S, then ramped down, then followed.
            standing = list(probe.last().pulse_width_us)
            lost_at, latencies['STANDING'] = lose(probe, supervisors[-1], signal.SIGKILL)
            supervisors.append(start_supervisor(ros_env, tmp_path, 2))   # it says SITTING
            assert wait_for(lambda: following(probe, lost_at, 'idle'), TIMEOUT_S)
            after = probe.since(lost_at)
            hold = [c for c in after if c.source == 'fault_hold']
            ramp = [c.pulse_width_us[0] for c in after if c.source == 'fault_ramp_down']
            assert hold and all(list(c.pulse_width_us) == pytest.approx(standing, abs=15.0)
                                for c in hold)
            assert all(c.source in ('pid', 'fault_hold', 'fault_ramp_down', 'idle')
                       for c in after)
            sources = [c.source for c in after if c.source != 'pid']
            assert sources == sorted(sources, key=['fault_hold', 'fault_ramp_down',
                                                   'idle'].index)   # hold, ramp, then zero
            assert all(b <= a for a, b in zip(ramp, ramp[1:]))
            assert sum(1 for w in ramp if 0.0 < w < 0.9 * standing[0]) >= 10   # a ramp, no cut

            # BUCKLE2, killed: the sit-down controller's levels ramp to zero.
            stand(probe)
            assert probe.request(RequestTransition.Request.SIT_DOWN).accepted
            probe.knee_deg, probe.knee_velocity_deg_s = 45.0, 85.0     # ONZOFF ZONE
            assert wait_for(lambda: probe.phase == BUCKLE2 and probe.last().source == 'onzoff'
                            and probe.last().pulse_width_us[0] == pytest.approx(160.0),
                            TIMEOUT_S)
            lost_at, latencies['BUCKLE2'] = lose(probe, supervisors[-1], signal.SIGKILL)
            assert wait_for(lambda: probe.last().source == 'fault_ramp_down'
                            and not any(probe.last().pulse_width_us), TIMEOUT_S)
            ramp = [c.pulse_width_us for c in probe.since(lost_at)
                    if c.source == 'fault_ramp_down']
            assert ramp[0][0] == pytest.approx(160.0, abs=2.0)
            assert all(b[0] <= a[0] for a, b in zip(ramp, ramp[1:]))
            assert sum(1 for c in ramp if 0.0 < c[0] < 150.0) >= 10
            assert all(c.phase == BUCKLE2 for c in probe.since(lost_at))
        finally:
            for process in supervisors:
                if process.process.poll() is None:
                    os.kill(process.process.pid, signal.SIGCONT)
                process.stop()
    probe.destroy_node()
    print('alarm latency after losing the supervisor, s: ' +
          ', '.join(f'{phase} {value:.3f}' for phase, value in latencies.items()))
    assert max(latencies.values()) < ALARM_BOUND_S, latencies
