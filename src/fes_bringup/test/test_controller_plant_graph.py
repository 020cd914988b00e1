"""
The real supervisor, controller and goniometer against the simulated plant, in lockstep.

Processes: plant (lockstep on /clock, 002's subject 1), goniometer (``source: sim``), supervisor
and controller, all on sim time. The stimulator and its emulator are left out (the main job,
``./fes session``, runs them): the test node passes each stim/command to the plant as the
delivered pulses (stim/delivered, stamped with the command's sample stamp), which is what an
ideal stimulator would deliver. The test asks the supervisor to stand up, waits for STANDING,
stands 2 s, asks it to sit down, and waits for SITTING; it reads the knee end velocity from the
plant's ground truth at the instant the supervisor enters SIT_DOWN. The same simulated patient
(same profile, arm share and noise seed) sits down once with each strategy: ONZOFF must end at
less than half the knee velocity of either On/Off or open loop. (Whether On/Off ends slower than
open loop depends on the patient: it does over paper 002's population, which the experiment's
test checks, but not for every one of them.)
"""

import bisect
import math
import threading
from typing import Dict, List, Tuple

from fes_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, stop_all, wait_for
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, SIT_DOWN, SITTING, STANDING
from fes_control.controllers.phases import STANDING_UP
from fes_msgs.msg import Phase, StimulationCommand, StimulationPulses
from fes_msgs.srv import RequestTransition
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState

TIMEOUT_S = 60.0
SIM = ['-p', 'use_sim_time:=true']


class Observer(Node):
    """Record the phases (with their sim-time stamps) and the plant's true knee state."""

    def __init__(self, context: object) -> None:
        super().__init__('observer', context=context)
        self.lock = threading.Lock()
        self.phases: List[Tuple[float, int]] = []
        self.truth_t: List[float] = []
        self.truth_velocity: List[float] = []
        self.create_subscription(Phase, 'phase', self.on_phase, LATCHED_QOS)
        self.create_subscription(JointState, 'plant/truth/joint_states', self.on_truth,
                                 SENSOR_QOS)
        self.client = self.create_client(RequestTransition, 'supervisor/request')
        self.delivered = self.create_publisher(StimulationPulses, 'stim/delivered', COMMAND_QOS)
        self.create_subscription(StimulationCommand, 'stim/command', self.on_command,
                                 COMMAND_QOS)

    def on_command(self, msg: StimulationCommand) -> None:
        pulses = StimulationPulses(pulse_width_us=msg.pulse_width_us, current_ma=msg.current_ma,
                                   pulses_per_period=[1] * 8, frequency_hz=[25.0] * 8)
        pulses.header.stamp = msg.header.stamp
        self.delivered.publish(pulses)

    def on_phase(self, msg: Phase) -> None:
        with self.lock:
            self.phases.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                                msg.phase))

    def on_truth(self, msg: JointState) -> None:
        index = list(msg.name).index('knee_left')
        with self.lock:
            self.truth_t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            self.truth_velocity.append(msg.velocity[index])

    def phase(self) -> int:
        with self.lock:
            return self.phases[-1][1] if self.phases else -1

    def sim_time(self) -> float:
        with self.lock:
            return self.truth_t[-1] if self.truth_t else 0.0

    def request(self, kind: int) -> bool:
        future = self.client.call_async(RequestTransition.Request(request=kind))
        assert wait_for(future.done, TIMEOUT_S)
        return future.result().accepted

    def knee_velocity_at(self, t_s: float) -> float:
        """Return the true knee velocity (deg/s) of the last truth sample at or before t_s."""
        with self.lock:
            index = bisect.bisect_right(self.truth_t, t_s) - 1
            return math.degrees(self.truth_velocity[index])


def run_session(strategy: str, ros_env: Dict[str, str], context: object,
                logs: object) -> Tuple[List[int], float]:
    """Run stand up, stand, sit down with ``strategy``; return the phases and end velocity."""
    observer = Observer(context)
    processes = [
        ('fes_plant_sim', 'plant', ['-p', 'mode:=lockstep', '-p', 'profile:=p1_paper002_female',
                                    '-p', 'seed:=3']),
        ('fes_sensors', 'goniometer', SIM + ['-p', 'source:=sim']),
        # No re-zeroing, as in the batch experiment: every strategy sees the same angle scale.
        ('fes_control', 'supervisor', SIM + ['-p', 'calibrate_on_standing:=false']),
        ('fes_control', 'controller', SIM + ['-p', f'sit_down_strategy:={strategy}']),
    ]
    nodes = [NodeProcess(package, executable, ros_env, args,
                         str(logs / f'{strategy}_{executable}.log'))
             for package, executable, args in processes]
    try:
        with SpinningExecutor(context, [observer]):
            assert observer.client.wait_for_service(timeout_sec=TIMEOUT_S)
            assert wait_for(lambda: observer.phase() == SITTING, TIMEOUT_S)
            assert wait_for(lambda: observer.request(RequestTransition.Request.STAND_UP),
                            TIMEOUT_S)
            assert wait_for(lambda: observer.phase() == STANDING, TIMEOUT_S)
            with observer.lock:
                standing_at = observer.phases[-1][0]
            # Stand for 2 s of sim time, then sit down.
            assert wait_for(lambda: observer.sim_time() >= standing_at + 2.0, TIMEOUT_S)
            assert observer.request(RequestTransition.Request.SIT_DOWN)
            assert wait_for(lambda: observer.phase() == SITTING, TIMEOUT_S)
            with observer.lock:
                phases = [phase for _, phase in observer.phases]
                entered = next(t for t, phase in observer.phases if phase == SIT_DOWN)
            return phases, observer.knee_velocity_at(entered)
    finally:
        stop_all(reversed(nodes))
        observer.destroy_node()


@pytest.mark.timeout(600)
def test_sessions_of_the_whole_graph_order_the_knee_end_velocities(
        rclpy_context: object, ros_env: Dict[str, str], tmp_path: object) -> None:
    end = {}
    for strategy in ('onzoff', 'onoff', 'open_loop'):
        phases, end[strategy] = run_session(strategy, ros_env, rclpy_context, tmp_path)
        assert phases == [SITTING, STANDING_UP, STANDING, BUCKLE1, BUCKLE2, SIT_DOWN, SITTING]
    print('knee end velocity, deg/s:', {s: round(v, 1) for s, v in end.items()})
    assert end['onzoff'] < 0.5 * min(end['onoff'], end['open_loop']), end
