"""
The lockstep order of the supervisor and controller executables: bit-exact, run after run.

A test node plays the lockstep world on sim time: for each 10 ms period it publishes /clock and
a joint_states sample of a toy knee, waits for the controller's stim/command of that sample,
and moves the knee with the commanded pulse widths (so any difference in when a phase is
applied feeds back into the samples that follow). The operator's requests are all made at the
start, scheduled at sim times. The scenario passes through every phase of a normal session and
the stand-up timeout: a first stand-up that sticks half-way and is abandoned into the
closed-loop sit-down, a second that stands, and a sit-down.

Two runs must give identical commands (stamp, source, phase, sequence, pulse widths, currents)
and identical phase messages, and both must equal the batch SessionController on the same toy
knee: the graph applies the phase decided on sample k from sample k + 1, as the batch does.
"""

import math
import threading
import time
from typing import Dict, List, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from fes_common.qos import COMMAND_QOS, deep_history, LATCHED_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_control.controllers.factory import load_config
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, SIT_DOWN, SITTING, STANDING
from fes_control.controllers.phases import STANDING_UP
from fes_control.supervisor.session_controller import ScriptedRequest, SessionController
from fes_control.supervisor.state_machine import REQUEST_SIT_DOWN, REQUEST_STAND_UP
from fes_control.supervisor.state_machine import supervisor_config
from fes_msgs.msg import Phase, StimulationCommand, StimulatorState
from fes_msgs.srv import RequestTransition
import numpy as np
from rclpy.context import Context
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
PERIOD_NS = 10_000_000
START_NS = 1_000_000_000          # the first sample at 1 s of sim time
SAMPLES = 460
# (sim time after the start, request): made at once, applied at their samples.
SCRIPT = [(0.1, REQUEST_STAND_UP), (2.0, REQUEST_STAND_UP), (3.3, REQUEST_SIT_DOWN)]
PARAMS = {'stand_up.left.ramp_time_s': 0.5, 'stand_up.right.ramp_time_s': 0.5,
          'stand_up.left.gluteal_ramp_start_s': 0.2, 'stand_up.right.gluteal_ramp_start_s': 0.2}
STAND_UP_TIMEOUT_S = 1.0
# The wall-time valve stays shut however long a loaded machine stalls the supervisor: the order
# is what this test checks, and a valve opened by a stall would change the run.
ANSWER_WAIT_S = 20.0
TIMEOUT_S = 20.0


class ToyKnee:
    """
    A first-order knee, deg: the stimulation against a gravity need, with a seat and a stop.

    Quadriceps extend it with a strength that grows with flexion, hamstrings flex it; the
    patient is weak until 1.9 s (the first stand-up sticks near 25 deg), strong afterwards.
    """

    def __init__(self) -> None:
        self.angle_deg = 90.0
        self.velocity_deg_s = 0.0

    def advance(self, t_s: float, pulse_width_us: np.ndarray) -> None:
        strength = 0.9 if t_s < 1.9 else 1.3
        flexion = math.sin(math.radians(self.angle_deg))
        need = 0.6 + 0.4 * flexion
        quadriceps = strength * (0.6 + 0.6 * flexion) * float(pulse_width_us[0]) / 320.0
        hamstrings = 0.6 * float(pulse_width_us[1]) / 250.0
        velocity = 400.0 * (need - quadriceps + hamstrings)
        angle = min(max(self.angle_deg + velocity * 0.01, -5.0), 90.0)
        self.velocity_deg_s = (angle - self.angle_deg) / 0.01
        self.angle_deg = angle

    def sample(self) -> Tuple[Dict[str, float], Dict[str, float]]:
        angle, velocity = math.radians(self.angle_deg), math.radians(self.velocity_deg_s)
        return ({'knee_left': angle, 'knee_right': angle},
                {'knee_left': velocity, 'knee_right': velocity})


class LockstepWorld(Node):
    """
    The lockstep world: /clock and a sample, then, on the sample's command, the next period.

    Records stim/command, phase and the controller's /diagnostics.
    """

    def __init__(self, context: Context) -> None:
        super().__init__('lockstep_world', context=context)
        self.lock = threading.Lock()
        self.knee = ToyKnee()
        self.next_k = 0
        self.done = threading.Event()
        self.commands: Dict[int, StimulationCommand] = {}
        self.phases: List[Phase] = []
        self.controller_status: Dict[str, str] = {}
        self.supervisor_status: Dict[str, str] = {}
        self.clock = self.create_publisher(Clock, '/clock', 10)
        self.joints = self.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.stim_state = self.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
        self.create_subscription(StimulationCommand, 'stim/command', self.on_command,
                                 deep_history(COMMAND_QOS, 2000))
        self.create_subscription(Phase, 'phase', self.on_phase, deep_history(LATCHED_QOS, 2000))
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 50)
        self.requests = self.create_client(RequestTransition, 'supervisor/request')

    def start(self) -> None:
        """Publish the first sample; the rest follow from the commands."""
        self.publish_sample(0)

    def on_command(self, msg: StimulationCommand) -> None:
        stamp_ns = Time.from_msg(msg.header.stamp).nanoseconds
        with self.lock:
            self.commands[stamp_ns] = msg
        k = self.next_k - 1
        if stamp_ns != START_NS + k * PERIOD_NS:
            return
        self.knee.advance(k * PERIOD_NS * 1e-9, np.asarray(msg.pulse_width_us))
        if self.next_k < SAMPLES:
            self.publish_sample(self.next_k)
        else:
            self.done.set()

    def on_phase(self, msg: Phase) -> None:
        with self.lock:
            self.phases.append(msg)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            with self.lock:
                if status.name.endswith('controller: output'):
                    self.controller_status = values
                elif status.name.endswith('supervisor: phase'):
                    self.supervisor_status = values

    def status(self) -> Dict[str, str]:
        with self.lock:
            return dict(self.controller_status)

    def publish_sample(self, k: int) -> None:
        self.next_k = k + 1
        stamp = Time(nanoseconds=START_NS + k * PERIOD_NS).to_msg()
        self.clock.publish(Clock(clock=stamp))
        angles, velocities = self.knee.sample()
        msg = JointState(name=JOINTS)
        msg.header.stamp = stamp
        msg.position = [0.0, angles['knee_left'], 0.0, 0.0, angles['knee_right'], 0.0]
        msg.velocity = [0.0, velocities['knee_left'], 0.0, 0.0, velocities['knee_right'], 0.0]
        self.joints.publish(msg)


def run_graph(context: Context, env: Dict[str, str], log_dir) -> Tuple[list, list, list, dict,
                                                                       float]:
    """Run the scenario once on fresh executables; return what it recorded."""
    world = LockstepWorld(context)
    params = ['-p', 'use_sim_time:=true',
              '-p', f'supervisor:stand_up_timeout_s:={STAND_UP_TIMEOUT_S}',
              '-p', f'controller:lockstep_answer_wait_s:={ANSWER_WAIT_S}']
    for name, value in PARAMS.items():
        params += ['-p', f'{name}:={value}']
    with SpinningExecutor(context, [world]), \
            NodeProcess('fes_control', 'supervisor', env, params,
                        str(log_dir / 'supervisor.log')), \
            NodeProcess('fes_control', 'controller', env, params,
                        str(log_dir / 'controller.log')):
        world.stim_state.publish(StimulatorState(
            device_state=StimulatorState.DEVICE_STIMULATING,
            envelope_state=StimulatorState.ENVELOPE_TRACKING, armed=True))
        assert world.requests.wait_for_service(timeout_sec=TIMEOUT_S)
        # The controller must hear the supervisor (alive, per-sample answers) before sample 0.
        assert wait_for(lambda: world.status().get('supervisor_alive') == 'True'
                        and world.status().get('per_sample_publishers') == '1', TIMEOUT_S)
        # The world hears the supervisor's latched phase before sample 0: phase messages
        # decided later are then received live, not as a late joiner's last one.
        assert wait_for(lambda: len(world.phases) > 0, TIMEOUT_S)
        futures = []
        for at_s, kind in SCRIPT:
            request = RequestTransition.Request(request=kind)
            request.apply_at = Time(nanoseconds=START_NS + int(at_s * 1e9)).to_msg()
            futures.append(world.requests.call_async(request))
        # Every request must be pending at the supervisor before its sample comes.
        assert wait_for(lambda: world.supervisor_status.get('scheduled_requests') == '3',
                        TIMEOUT_S)
        started = time.monotonic()
        world.start()
        assert world.done.wait(TIMEOUT_S * 3), f'stuck at sample {world.next_k - 1}'
        wall_s = time.monotonic() - started
        assert wait_for(lambda: all(f.done() for f in futures), TIMEOUT_S)
        answers = [(f.result().accepted, f.result().message) for f in futures]
        # The counters after the last sample (diagnostics come once a second).
        seen = world.status().get('commands')
        assert wait_for(lambda: world.status().get('commands') != seen, TIMEOUT_S)
        status = world.status()
        assert world.supervisor_status.get('requests_late') == '0'
    commands = [world.commands[START_NS + k * PERIOD_NS] for k in range(SAMPLES)]
    phases = list(world.phases)
    world.destroy_node()
    return commands, phases, answers, status, wall_s


def command_row(msg: StimulationCommand) -> tuple:
    return (Time.from_msg(msg.header.stamp).nanoseconds - START_NS, msg.source, msg.phase,
            msg.sequence, tuple(msg.pulse_width_us), tuple(msg.current_ma))


def phase_row(msg: Phase) -> tuple:
    return (Time.from_msg(msg.header.stamp).nanoseconds - START_NS, msg.phase,
            msg.previous_phase, msg.reason)


def batch_run() -> Tuple[List[np.ndarray], List[str]]:
    """Run the same scenario through the batch SessionController (no ROS)."""
    cfg = load_config(PARAMS)
    session = SessionController(
        cfg, supervisor_config(cfg, stand_up_timeout_s=STAND_UP_TIMEOUT_S),
        [ScriptedRequest((START_NS + int(at_s * 1e9)) * 1e-9, kind) for at_s, kind in SCRIPT])
    knee = ToyKnee()
    widths, sources = [], []
    for k in range(SAMPLES):
        stamp = Time(nanoseconds=START_NS + k * PERIOD_NS).to_msg()
        pulse_width, _ = session.step(stamp.sec + stamp.nanosec * 1e-9, *knee.sample())
        widths.append(pulse_width.astype(np.float32))   # what the message carries
        sources.append(session.source)
        knee.advance(k * PERIOD_NS * 1e-9, widths[-1])
    return widths, sources


def test_two_lockstep_runs_are_identical_and_equal_the_batch(rclpy_context: Context,
                                                             ros_env: Dict[str, str],
                                                             tmp_path) -> None:
    runs = []
    for index in range(2):
        log_dir = tmp_path / f'run{index}'
        log_dir.mkdir()
        runs.append(run_graph(rclpy_context, ros_env, log_dir))
    (first, first_phases, answers, status, wall_s), (second, second_phases, *_) = runs
    print(f'lockstep scenario: {SAMPLES} samples in {wall_s:.1f} s of wall time; the controller '
          f"waited for the supervisor on {status['samples_waited']} of them")
    assert [command_row(c) for c in first] == [command_row(c) for c in second]
    assert [phase_row(p) for p in first_phases] == [phase_row(p) for p in second_phases]
    widths, sources = batch_run()
    assert [c.source for c in first] == sources
    assert [tuple(c.pulse_width_us) for c in first] == [tuple(w) for w in widths]
    # The scenario went where it should: timeout, sit-down, stand, sit-down.
    assert all(accepted for accepted, _ in answers), answers
    entered = [p.phase for p in first_phases]
    assert entered == [SITTING, STANDING_UP, BUCKLE1, BUCKLE2, SIT_DOWN, SITTING, STANDING_UP,
                       STANDING, BUCKLE1, BUCKLE2, SIT_DOWN, SITTING], entered
    assert 'stand-up timeout' in first_phases[2].reason
    # Every phase message is stamped with the sample it was decided on.
    sample_stamps = {Time.from_msg(c.header.stamp).nanoseconds for c in first}
    assert all(Time.from_msg(p.header.stamp).nanoseconds in sample_stamps
               for p in first_phases[1:])
    # No sample was run without the supervisor's answer (the wall-time valve never opened).
    assert status['verdict_wait_timeouts'] == '0' and status['samples_rejected'] == '0'
