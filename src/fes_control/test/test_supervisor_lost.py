"""
The supervisor stalled, killed and restarted under the real controller executable.

A probe plays the goniometer (joint_states at 100 Hz on wall time), the stimulator (stim/state,
its e-stop service) and the operator, and records stim/command and the controller's
/diagnostics with their arrival times. The supervisor's liveliness on ``phase`` is the only way
the controller can learn that it is gone: the controller must raise its alarm and run the
reaction of docs/contracts.md on its output, in each phase tried here (the pure tests of
test_supervisor_follower.py take every phase):
- SITTING, a second phase publisher saying STANDING_UP: alarm, refused, zero;
- SITTING, stopped: alarm, zero; a new supervisor is followed at once;
- STANDING, stalled (SIGSTOP) and resumed: the standing pattern is held, then the standing
  controller runs again;
- BUCKLE2, stalled and resumed: every channel ramps from the sit-down controller's levels
  towards zero, then the sit-down controller runs again;
- STANDING, killed (SIGKILL), a new supervisor started (it says SITTING): the pattern is held
  for ``supervisor_lost_hold_s`` whatever the new supervisor says, then ramps to zero; the new
  supervisor is followed once DDS has dropped the dead one from the graph.
"""

import os
import signal
import time
from typing import Dict, List

from fes_common.contract import PHASE_LIVELINESS_ASSERT_S
from fes_common.qos import PHASE_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_control.bench_supervisor_loss import following, lose, LossProbe, ROS_ARGS
from fes_control.bench_supervisor_loss import stand, start_supervisor, TIMEOUT_S
from fes_control.controllers.phases import BUCKLE2, SITTING, STANDING, STANDING_UP
from fes_msgs.msg import Phase
from fes_msgs.srv import RequestTransition
import pytest
from rclpy.clock import Clock, ClockType
from rclpy.context import Context

# The alarm must come from the liveliness lease (fes_common.contract.PHASE_LIVELINESS_LEASE_S),
# not from DDS noticing a dead participant (tens of seconds). This is not the timing goal: the
# figures against 0.5 s are measured by `./fes bench supervisor_loss`.
ALARM_BOUND_S = 1.5
# DDS keeps a crashed process's endpoints in the graph for about 20 s.
LINGER_S = 40.0


def test_losing_the_supervisor_in_each_phase(rclpy_context: Context, ros_env: Dict[str, str],
                                             tmp_path) -> None:
    probe = LossProbe(rclpy_context)
    latencies: Dict[str, float] = {}
    supervisors: List[NodeProcess] = []
    with SpinningExecutor(rclpy_context, [probe]), \
            NodeProcess('fes_control', 'controller', ros_env, ROS_ARGS,
                        str(tmp_path / 'controller.log')):
        try:
            probe.report_armed()
            supervisors.append(start_supervisor(ros_env, tmp_path, 0))
            assert probe.request_client.wait_for_service(timeout_sec=TIMEOUT_S)
            assert wait_for(lambda: bool(probe.since(0.0)), TIMEOUT_S)
            time.sleep(1.0)                      # the controller has heard the supervisor

            # A second supervisor-like publisher of phase (asserting its liveliness) says
            # STANDING_UP: refused, alarm.
            stray = probe.create_publisher(Phase, 'phase', PHASE_QOS)
            asserting = probe.create_timer(PHASE_LIVELINESS_ASSERT_S, stray.assert_liveliness,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
            strayed_at = time.monotonic()
            assert wait_for(lambda: probe.alarm_since(strayed_at, 'phase publishers'), TIMEOUT_S)
            for _ in range(20):
                stray.publish(Phase(phase=STANDING_UP, previous_phase=SITTING, reason='stray'))
                time.sleep(0.02)
            time.sleep(0.3)
            assert all(c.source == 'idle' for c in probe.since(strayed_at))
            probe.destroy_timer(asserting)
            probe.destroy_publisher(stray)
            assert wait_for(lambda: probe.count_publishers('phase') == 1, TIMEOUT_S)

            # SITTING, stopped (SIGTERM: it leaves the graph at once): alarm, zero; a new
            # supervisor is followed at once.
            lost_at, latencies['SITTING stopped'] = lose(probe, supervisors[-1], signal.SIGTERM)
            time.sleep(0.5)
            assert all(c.source == 'idle' and not any(c.pulse_width_us)
                       for c in probe.since(lost_at))
            supervisors[-1].stop()
            supervisors.append(start_supervisor(ros_env, tmp_path, 1))

            # STANDING, stalled then resumed: held, then the standing controller again.
            stand(probe)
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

            # BUCKLE2, stalled: the sit-down controller's levels ramp towards zero; resumed
            # (still sitting down): the sit-down controller again.
            assert probe.request(RequestTransition.Request.SIT_DOWN).accepted
            probe.knee_deg, probe.knee_velocity_deg_s = 45.0, 85.0     # ONZOFF ZONE
            assert wait_for(lambda: probe.phase == BUCKLE2 and probe.last().source == 'onzoff'
                            and probe.last().pulse_width_us[0] == pytest.approx(160.0),
                            TIMEOUT_S)
            lost_at, latencies['BUCKLE2 stalled'] = lose(probe, supervisors[-1], signal.SIGSTOP)
            time.sleep(0.5)
            ramp = [c.pulse_width_us for c in probe.since(lost_at)
                    if c.source == 'fault_ramp_down']
            assert ramp[0][0] == pytest.approx(160.0, abs=2.0) and ramp[-1][0] < 150.0
            assert all(b[0] <= a[0] for a, b in zip(ramp, ramp[1:]))
            assert all(c.phase == BUCKLE2 for c in probe.since(lost_at))
            os.kill(supervisors[-1].process.pid, signal.SIGCONT)
            resumed_at = time.monotonic()
            assert wait_for(lambda: following(probe, resumed_at, 'onzoff')
                            and probe.last().pulse_width_us[0] == pytest.approx(160.0),
                            TIMEOUT_S)

            # STANDING, killed and replaced: held, ramped down; the new supervisor (it says
            # SITTING) is followed once the output is zero and DDS has dropped the dead one.
            probe.knee_deg, probe.knee_velocity_deg_s = 90.0, 0.0
            assert wait_for(lambda: probe.phase == SITTING, TIMEOUT_S)
            standing = stand(probe)
            lost_at, latencies['STANDING killed'] = lose(probe, supervisors[-1], signal.SIGKILL)
            supervisors.append(start_supervisor(ros_env, tmp_path, 2))
            assert wait_for(lambda: probe.last().source == 'fault_ramp_down'
                            and not any(probe.last().pulse_width_us), TIMEOUT_S)
            assert wait_for(lambda: following(probe, lost_at, 'idle'), LINGER_S)
            after = probe.since(lost_at)
            hold = [c for c in after if c.source == 'fault_hold']
            ramp = [c.pulse_width_us[0] for c in after if c.source == 'fault_ramp_down']
            assert hold and all(list(c.pulse_width_us) == pytest.approx(standing, abs=15.0)
                                for c in hold)
            sources = [c.source for c in after if c.source != 'pid']
            assert sources == sorted(sources, key=['fault_hold', 'fault_ramp_down',
                                                   'idle'].index)   # hold, ramp, then zero
            assert all(b <= a for a, b in zip(ramp, ramp[1:]))
            assert sum(1 for w in ramp if 0.0 < w < 0.9 * standing[0]) >= 10   # a ramp, no cut
        finally:
            for process in supervisors:
                if process.process.poll() is None:
                    os.kill(process.process.pid, signal.SIGCONT)
                process.stop()
    probe.destroy_node()
    print('alarm latency after losing the supervisor, s: ' +
          ', '.join(f'{phase} {value:.3f}' for phase, value in latencies.items()))
    assert max(latencies.values()) < ALARM_BOUND_S, latencies
