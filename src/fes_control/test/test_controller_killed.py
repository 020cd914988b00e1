"""
Fault row: the controller node killed while standing: the stimulator ramps down, no cut.

The real supervisor, controller, stimulator and stimulator_emulator executables (the stimulator
talking ScienceMode2 to the emulator over a pty); a probe plays the goniometer. Once standing, the
controller gets SIGKILL; what the stimulator reports it delivers (stim/state) must then hold and
ramp to zero, never step from the standing level to zero.
"""

import math
import threading
from typing import List, Tuple

from fes_common.qos import LATCHED_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_control.controllers.phases import STANDING
from fes_msgs.msg import Phase, StimulatorState
from fes_msgs.srv import RequestTransition
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
TIMEOUT_S = 20.0


class Goniometer(Node):
    """Publish joint_states at 100 Hz; record the phase and the stimulator's delivered output."""

    def __init__(self, context: object) -> None:
        super().__init__('probe', context=context)
        self.lock = threading.Lock()
        self.knee_deg = 90.0
        self.phase = None
        self.delivered: List[Tuple[float, float]] = []   # (wall time, channel 1 pulse width)
        self.publisher = self.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.create_subscription(Phase, 'phase', self.on_phase, LATCHED_QOS)
        # A deep queue: under load a depth-1 reader would keep only the newest report.
        deep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(StimulatorState, 'stim/state', self.on_state, deep)
        self.request_client = self.create_client(RequestTransition, 'supervisor/request')
        self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        msg = JointState(name=JOINTS)
        msg.header.stamp = self.get_clock().now().to_msg()
        angle = math.radians(self.knee_deg)
        msg.position = [0.0, angle, 0.0, 0.0, angle, 0.0]
        msg.velocity = [0.0] * 6
        self.publisher.publish(msg)

    def on_phase(self, msg: Phase) -> None:
        self.phase = msg.phase

    def on_state(self, msg: StimulatorState) -> None:
        with self.lock:
            self.delivered.append((self.get_clock().now().nanoseconds * 1e-9,
                                   float(msg.pulse_width_us[0]), msg.armed))

    def last_delivered(self) -> float:
        with self.lock:
            return self.delivered[-1][1] if self.delivered else -1.0

    def armed(self) -> bool:
        with self.lock:
            return bool(self.delivered) and self.delivered[-1][2]


def test_controller_killed_while_standing_ramps_down(rclpy_context: object, ros_env: dict,
                                                     tmp_path: object) -> None:
    link = str(tmp_path / 'stimulator_pty')
    probe = Goniometer(rclpy_context)
    timing = ['-p', 'supervisor:sensor_timeout_s:=1.0', '-p', 'stand_up.left.ramp_time_s:=0.5',
              '-p', 'stand_up.right.ramp_time_s:=0.5',
              '-p', 'stand_up.left.gluteal_ramp_start_s:=0.2',
              '-p', 'stand_up.right.gluteal_ramp_start_s:=0.2']
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_stimulator', 'stimulator_emulator', ros_env,
                        ['-p', f'link:={link}'], str(tmp_path / 'emulator.log')), \
            NodeProcess('fes_stimulator', 'stimulator', ros_env,
                        ['-p', f'port:={link}', '-p', 'autostart:=true',
                         '-p', 'timeout.hold_s:=0.3', '-p', 'timeout.ramp_down_s:=1.5',
                         # Wall-clock stamps on a loaded 2-core machine: wide age and timeout.
                         '-p', 'command_max_age_s:=2.0', '-p', 'timeout.command_timeout_s:=0.5',
                         '-p', 'max_pulse_width_us:=[' + ','.join(['400.0'] * 8) + ']',
                         '-p', 'max_current_ma:=[' + ','.join(['120.0'] * 8) + ']'],
                        str(tmp_path / 'stimulator.log')), \
            NodeProcess('fes_control', 'supervisor', ros_env, timing,
                        str(tmp_path / 'supervisor.log')), \
            NodeProcess('fes_control', 'controller', ros_env, timing,
                        str(tmp_path / 'controller.log')) as controller:
        assert probe.request_client.wait_for_service(timeout_sec=TIMEOUT_S)
        assert wait_for(probe.armed, TIMEOUT_S)
        future = probe.request_client.call_async(
            RequestTransition.Request(request=RequestTransition.Request.STAND_UP))
        assert wait_for(future.done, TIMEOUT_S) and future.result().accepted
        assert wait_for(lambda: probe.last_delivered() >= 300.0, TIMEOUT_S)
        probe.knee_deg = 4.0
        assert wait_for(lambda: probe.phase == STANDING, TIMEOUT_S)
        assert wait_for(lambda: probe.last_delivered() >= 300.0, TIMEOUT_S)
        standing_level = probe.last_delivered()
        with probe.lock:
            killed_at = len(probe.delivered)
        controller.process.kill()
        assert wait_for(lambda: probe.last_delivered() == 0.0, TIMEOUT_S)
        with probe.lock:
            after = [width for _, width, _ in probe.delivered[killed_at:]]
    probe.destroy_node()
    trace = [round(w) for w in after]
    assert after[0] >= 0.9 * standing_level, trace                      # held first
    # Never above what the standing controller asks at most (pid quadriceps_max_us, 320 us).
    assert max(after) <= 320.0 + 1e-3, trace
    # A ramp, not a cut: no step down between two reports larger than half the standing
    # level, and many reports between 10 % and 90 % of it.
    assert max(a - b for a, b in zip(after, after[1:])) < 0.5 * standing_level, trace
    between = [w for w in after if 0.1 * standing_level < w < 0.9 * standing_level]
    assert len(between) >= 5, trace
