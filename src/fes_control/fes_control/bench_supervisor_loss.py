"""
Benchmark: how soon the controller notices a lost supervisor, and acts on its output.

``./fes bench supervisor_loss [--repeats 10]`` starts the controller executable and, for each
repeat, a supervisor executable; a probe node plays the goniometer (100 Hz, wall time), the
stimulator (stim/state, e-stop service) and the operator. Each repeat stands up, then kills the
supervisor (SIGKILL, or SIGSTOP for a stall on odd repeats) and measures, from the signal:
- the alarm: the first ERROR status of the controller on /diagnostics;
- the reaction: the first ``fault_hold`` command on stim/command.
It prints the median and max of both and the machine. The contract (docs/contracts.md) is
within 0.5 s of wall time; the lease is fes_common.contract.PHASE_LIVELINESS_LEASE_S.
``LossProbe`` and the helpers below serve the graph test of the same behaviour too.
"""

import argparse
import math
import os
import pathlib
import signal
import statistics
import tempfile
import threading
import time
from typing import Callable, Dict, List, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from fes_common.contract import JOINT_NAMES, PHASE_LIVELINESS_LEASE_S
from fes_common.domains import DomainLease, isolated_ros_environment
from fes_common.host import describe_machine
from fes_common.processes import NodeProcess
from fes_common.qos import COMMAND_QOS, deep_history, LATCHED_QOS, SENSOR_QOS
from fes_common.ros_env import default_to_localhost_discovery
from fes_common.spinning import SpinningExecutor, wait_for
from fes_control.controllers.phases import STANDING
from fes_msgs.msg import Phase, StimulationCommand, StimulatorState
from fes_msgs.srv import RequestTransition
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

JOINTS = list(JOINT_NAMES)
TIMEOUT_S = 20.0
# Short stand-up ramp, hold and ramp-down so that a repeat takes a few seconds; a wide stale
# window (the supervisor's widest) because wall-clock samples come late on a loaded machine, and
# because a supervisor resumed after a stall (SIGSTOP for the alarm plus up to 0.5 s in
# test_supervisor_lost.py) judges its last sample's age before it reads the queued ones: a stall
# longer than the window would resume into FAULT.
HOLD_S = 1.0
RAMP_S = 1.0
PARAMETERS = {'stand_up.left.ramp_time_s': 0.5, 'stand_up.right.ramp_time_s': 0.5,
              'stand_up.left.gluteal_ramp_start_s': 0.2,
              'stand_up.right.gluteal_ramp_start_s': 0.2, 'fallback_ramp_down_s': RAMP_S,
              'controller:supervisor_lost_hold_s': HOLD_S, 'supervisor:sensor_timeout_s': 2.0}
# A parameter of one node only is addressed to it ('node:name'): every node refuses a parameter it
# does not declare.
ROS_ARGS = [item for name, value in PARAMETERS.items() for item in ('-p', f'{name}:={value}')]


class KneeProbe(Node):
    """The goniometer (both knees, 100 Hz) and the operator's client; tracks the phase."""

    def __init__(self, name: str, context: Context) -> None:
        super().__init__(name, context=context)
        self.lock = threading.Lock()
        self.knee_deg = 90.0
        self.knee_velocity_deg_s = 0.0
        self.phase: Optional[int] = None
        self.joints = self.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.create_subscription(Phase, 'phase', self.on_phase, LATCHED_QOS)
        self.request_client = self.create_client(RequestTransition, 'supervisor/request')
        self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        """Publish one goniometer sample."""
        msg = JointState(name=JOINTS)
        msg.header.stamp = self.get_clock().now().to_msg()
        angle, velocity = math.radians(self.knee_deg), math.radians(self.knee_velocity_deg_s)
        msg.position = [0.0, angle, 0.0, 0.0, angle, 0.0]
        msg.velocity = [0.0, velocity, 0.0, 0.0, velocity, 0.0]
        self.joints.publish(msg)

    def on_phase(self, msg: Phase) -> None:
        """Track the supervisor's phase."""
        self.phase = msg.phase


class LossProbe(KneeProbe):
    """Goniometer, stimulator stand-in and operator; records commands and the alarms."""

    def __init__(self, context: Context) -> None:
        super().__init__('loss_probe', context)
        self.commands: List[Tuple[float, StimulationCommand]] = []
        self.alarms: List[Tuple[float, str]] = []     # the controller's ERROR statuses
        self.stim_state = self.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
        self.create_subscription(StimulationCommand, 'stim/command', self.on_command,
                                 deep_history(COMMAND_QOS))
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 100)
        self.create_service(Trigger, 'emergency_stop', self.on_estop)

    def on_command(self, msg: StimulationCommand) -> None:
        """Record a command with its arrival time."""
        with self.lock:
            self.commands.append((time.monotonic(), msg))

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Record the controller's ERROR statuses with their arrival time."""
        for status in msg.status:
            if status.name.endswith('controller: output') \
                    and status.level == DiagnosticStatus.ERROR:
                with self.lock:
                    self.alarms.append((time.monotonic(), status.message))

    def on_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """Acknowledge the e-stop, as the stimulator would."""
        response.success = True
        return response

    def report_armed(self) -> None:
        """Publish a stimulator that is armed and tracking."""
        self.stim_state.publish(StimulatorState(
            device_state=StimulatorState.DEVICE_STIMULATING,
            envelope_state=StimulatorState.ENVELOPE_TRACKING, armed=True))

    def since(self, t: float) -> List[StimulationCommand]:
        """Return the commands that arrived at or after ``t``."""
        with self.lock:
            return [msg for when, msg in self.commands if when >= t]

    def first_since(self, t: float, source: str) -> Optional[float]:
        """Return when the first command from ``source`` arrived at or after ``t``."""
        with self.lock:
            return next((when for when, msg in self.commands
                         if when >= t and msg.source == source), None)

    def alarm_since(self, t: float, text: str = '') -> Optional[Tuple[float, str]]:
        """Return the first alarm at or after ``t`` whose message contains ``text``."""
        with self.lock:
            return next(((when, message) for when, message in self.alarms
                         if when >= t and text in message), None)

    def last(self) -> StimulationCommand:
        """Return the last command."""
        with self.lock:
            return self.commands[-1][1]

    def request(self, kind: int) -> RequestTransition.Response:
        """Ask until answered: a request sent before a new supervisor is matched is lost."""
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:
            if not self.request_client.wait_for_service(timeout_sec=TIMEOUT_S):
                break
            future = self.request_client.call_async(RequestTransition.Request(request=kind))
            if wait_for(future.done, 2.0):
                return future.result()
            self.request_client.remove_pending_request(future)
        raise RuntimeError(f'no answer to request {kind}')


def require(condition: Callable[[], bool], what: str) -> None:
    """Wait for ``condition``; raise naming ``what`` if it does not come."""
    if not wait_for(condition, TIMEOUT_S):
        raise RuntimeError(f'timed out waiting for {what}')


def start_supervisor(env: Dict[str, str], log_dir: pathlib.Path, index: int) -> NodeProcess:
    """Start a supervisor executable with the short timings."""
    return NodeProcess('fes_control', 'supervisor', env, ROS_ARGS,
                       str(log_dir / f'supervisor{index}.log'))


def following(probe: LossProbe, t: float, source: str) -> bool:
    """Return True once the controller's commands since ``t`` come from ``source``."""
    return any(c.source == source for c in probe.since(t)) and probe.last().source == source


def stand(probe: LossProbe) -> List[float]:
    """Stand up under the running supervisor; return the standing controller's pulse widths."""
    probe.knee_deg = 90.0
    require(lambda: bool(probe.since(0.0)), 'commands from the controller')
    require(lambda: probe.request(RequestTransition.Request.STAND_UP).accepted, 'STAND_UP')
    require(lambda: probe.last().source == 'stand_up_ramp'
            and probe.last().pulse_width_us[0] >= 319.0, 'the end of the stand-up ramp')
    probe.knee_deg = 4.0
    require(lambda: probe.phase == STANDING and probe.last().source == 'pid', 'STANDING')
    return list(probe.last().pulse_width_us)


def lose(probe: LossProbe, process: NodeProcess, how: int) -> Tuple[float, float]:
    """Kill or stop the supervisor; return (when, seconds until the controller's alarm)."""
    lost_at = time.monotonic()
    os.kill(process.process.pid, how)
    require(lambda: probe.alarm_since(lost_at, 'supervisor lost') is not None, 'the alarm')
    when, _ = probe.alarm_since(lost_at, 'supervisor lost')
    return lost_at, when - lost_at


def measure(repeats: int, context: Context, env: Dict[str, str],
            log_dir: pathlib.Path) -> Tuple[List[float], List[float]]:
    """Run the repeats; return the alarm and reaction latencies, s."""
    probe = LossProbe(context)
    alarms: List[float] = []
    reactions: List[float] = []
    with SpinningExecutor(context, [probe]), \
            NodeProcess('fes_control', 'controller', env, ROS_ARGS,
                        str(log_dir / 'controller.log')):
        probe.report_armed()
        for index in range(repeats):
            supervisor = start_supervisor(env, log_dir, index)
            try:
                stand(probe)
                how = signal.SIGSTOP if index % 2 else signal.SIGKILL
                lost_at, alarm = lose(probe, supervisor, how)
                require(lambda: probe.first_since(lost_at, 'fault_hold') is not None,
                        'the standing pattern held')
                alarms.append(alarm)
                reactions.append(probe.first_since(lost_at, 'fault_hold') - lost_at)
                print(f'  repeat {index + 1}: {"stall" if how == signal.SIGSTOP else "kill"}, '
                      f'alarm {alarm:.3f} s, fault_hold {reactions[-1]:.3f} s', flush=True)
                # Held, then ramped to zero (nobody is left to sit the patient down).
                require(lambda: probe.last().source == 'fault_ramp_down'
                        and not any(probe.last().pulse_width_us), 'the ramp-down to zero')
            finally:
                os.kill(supervisor.process.pid, signal.SIGCONT)
                supervisor.process.kill()
                supervisor.stop()
    probe.destroy_node()
    return alarms, reactions


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(prog='./fes bench supervisor_loss',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=10)
    args = parser.parse_args()
    default_to_localhost_discovery()
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    os.environ.update(env)
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    try:
        with tempfile.TemporaryDirectory(prefix='fes_supervisor_loss_') as work:
            alarms, reactions = measure(args.repeats, context, env, pathlib.Path(work))
    finally:
        rclpy.try_shutdown(context=context)
        lease.release()
    print(f'supervisor lost -> controller alarm on /diagnostics: median '
          f'{statistics.median(alarms):.3f} s, max {max(alarms):.3f} s ({len(alarms)} repeats)')
    print(f'supervisor lost -> first fault_hold command: median '
          f'{statistics.median(reactions):.3f} s, max {max(reactions):.3f} s; liveliness lease '
          f'{PHASE_LIVELINESS_LEASE_S} s')
    print(describe_machine())


if __name__ == '__main__':
    main()
