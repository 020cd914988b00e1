"""
A synthetic session through the real controller and recorder nodes, on sim time, replayed.

This test plays a scripted supervisor, goniometer, stimulator state and clock (phase,
joint_states, stim/state, /clock, as a lockstep graph has them); the real ``controller`` node
computes the commands and the real ``recorder`` writes the session. The script sits, stands up,
stands, sits down, stands up again, and then the stimulator faults while standing: the
supervisor enters FAULT, and the controller, seeing the fault on stim/state, commands zero on
its timer instead of holding the standing pattern. The offline replay, with the controller and
parameters it finds in the recording, must reproduce every recorded command exactly, the FAULT
timer commands included; without the recorded stim/state it must not. Run as a script, it
writes the session to bags/ as a regression fixture (``python
src/fes_recording/test/test_record_sample_session.py``).
"""

import contextlib
import math
import pathlib
import sys
import time
from typing import Dict, List

from builtin_interfaces.msg import Time
from fes_common.contract import JOINT_NAMES
from fes_common.qos import LATCHED_QOS, PER_SAMPLE_PHASE_QOS, PHASE_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, wait_for
from fes_msgs.msg import Phase, StimulatorState
from fes_recording import bag_reader
from fes_recording.replay import cli as replay
from fes_recording.replay import open_loop
import pytest
from rclpy.context import Context
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

REPO = pathlib.Path(__file__).resolve().parents[3]
CONTROLLER_PARAMS = REPO / 'config' / 'controllers' / 'controllers.yaml'
JOINTS = list(JOINT_NAMES)
RATE_HZ = 100
START_S = 100.0             # stamp of the first scripted sample
SEATED, UPRIGHT = 1.57, 0.09
# (first sample, phase): the scripted supervisor's timeline, 5.7 s of session.
TIMELINE = [(0, Phase.SITTING), (50, Phase.STANDING_UP), (150, Phase.STANDING),
            (250, Phase.BUCKLE1), (300, Phase.BUCKLE2), (400, Phase.SIT_DOWN),
            (440, Phase.SITTING), (450, Phase.STANDING_UP), (500, Phase.STANDING),
            (523, Phase.FAULT)]
STIMULATOR_FAULT = 520      # the sample at which stim/state first reports the device fault
SAMPLES = 570
FIXTURE = 'sample_synthetic_stim_fault'     # bags/<FIXTURE>.mcap, written by main()


def knee_angle(i: int) -> float:
    """Scripted left knee flexion, rad: seated, rise, stand with sway, sit down; again."""
    if i >= 440:
        if i < 450:
            return SEATED
        if i < 500:
            return SEATED + (UPRIGHT - SEATED) * (i - 450) / 50
        return UPRIGHT + 0.02 * math.sin(2 * math.pi * (i - 500) / 50)
    if i < 50:
        return SEATED
    if i < 150:
        return SEATED + (UPRIGHT - SEATED) * (i - 50) / 100
    if i < 250:
        return UPRIGHT + 0.02 * math.sin(2 * math.pi * (i - 150) / 50)
    if i < 300:
        return UPRIGHT + 0.16 * (i - 250) / 50
    if i < 400:
        return 0.25 + 1.2 * (i - 300) / 100
    return 1.45 + 0.12 * (i - 400) / 40


def joint_state(i: int, stamp_s: float) -> JointState:
    msg = JointState()
    msg.header.stamp.sec = int(stamp_s)
    msg.header.stamp.nanosec = int(round((stamp_s - int(stamp_s)) * 1e9))
    msg.name = JOINTS
    left = knee_angle(i)
    right = 0.98 * left + 0.01
    rate = (knee_angle(i) - knee_angle(i - 1)) * RATE_HZ if i > 0 else 0.0
    msg.position = [0.8 * left, left, 0.1, 0.8 * right, right, 0.1]
    msg.velocity = [0.8 * rate, rate, 0.0, 0.8 * rate * 0.98, rate * 0.98, 0.0]
    return msg


def stimulator_state(i: int) -> StimulatorState:
    """Scripted stim/state: stimulating, then from STIMULATOR_FAULT on a latched device fault."""
    faulted = i >= STIMULATOR_FAULT
    return StimulatorState(
        protocol='sciencemode2', port='/dev/scripted',
        device_state=StimulatorState.DEVICE_FAULT if faulted else
        StimulatorState.DEVICE_STIMULATING,
        envelope_state=StimulatorState.ENVELOPE_FAULT if faulted else
        StimulatorState.ENVELOPE_TRACKING,
        armed=not faulted, fault='missing acks (scripted)' if faulted else '')


def _count(path: pathlib.Path, topic: str, since_ns: int = 0) -> int:
    """Count the messages of ``topic`` stamped at or after ``since_ns`` already in the file."""
    with bag_reader.snapshot(str(path)) as copy:
        return sum(1 for _, _, m in bag_reader.iter_decoded(copy, topics=[topic])
                   if open_loop.stamp_ns(m.header.stamp) >= since_ns) if copy else 0


def record_session(context: Context, env: Dict[str, str], output_dir: pathlib.Path,
                   name: str) -> pathlib.Path:
    """Run the scripted graph with the real controller and recorder; return the MCAP path."""
    node = Node('scripted_supervisor', context=context)
    # As the supervisor does: transitions on `phase` with the liveliness contract, and after
    # every sample the phase then in force on `phase/per_sample` (docs/contracts.md).
    phase_pub = node.create_publisher(Phase, 'phase', PHASE_QOS)
    per_sample_pub = node.create_publisher(Phase, 'phase/per_sample', PER_SAMPLE_PHASE_QOS)
    in_force = {'phase': Phase.SITTING, 'previous': Phase.SITTING}
    joints_pub = node.create_publisher(JointState, 'joint_states', SENSOR_QOS)
    state_pub = node.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    path = output_dir / f'{name}.mcap'
    recorder_args = ['-p', f'output_dir:={output_dir}', '-p', f'session_name:={name}',
                     '-p', 'chunk_interval_s:=0.05', '-p', 'discovery_period_s:=0.05',
                     '-p', f'controller_params_file:={CONTROLLER_PARAMS}',
                     '-p', 'exclude_regex:=["/rosout"]', '-p', 'use_sim_time:=true']

    def publish_sample(i: int, stamp_s: float, scripted: bool = False) -> None:
        """
        Publish the clock, the stimulator state (every other sample), the sample, its phase.

        ``scripted``: the phase TIMELINE gives sample i + 1 is decided on sample i, as the
        supervisor decides it (the transition stamped with sample i, then the per-sample answer).
        """
        stamp = Time(sec=int(stamp_s), nanosec=int(round((stamp_s % 1) * 1e9)))
        clock_pub.publish(Clock(clock=stamp))
        if i % 2 == 0:
            state_pub.publish(stimulator_state(i))
        joints_pub.publish(joint_state(i, stamp_s))
        phase_pub.assert_liveliness()
        for first, phase in TIMELINE if scripted else ():
            if first == i + 1 and phase != in_force['phase']:
                transition = Phase(phase=phase, previous_phase=in_force['phase'],
                                   reason='scripted')
                transition.header.stamp = stamp
                phase_pub.publish(transition)
                in_force['previous'], in_force['phase'] = in_force['phase'], phase
        answer = Phase(phase=in_force['phase'], previous_phase=in_force['previous'],
                       reason='scripted')
        answer.header.stamp = stamp
        per_sample_pub.publish(answer)
    phase_pub.publish(Phase(phase=Phase.SITTING, previous_phase=Phase.SITTING, reason='start'))
    with contextlib.ExitStack() as processes:
        recorder = processes.enter_context(NodeProcess(
            'fes_recording', 'recorder', env, recorder_args,
            log_path=str(output_dir / f'{name}_recorder.log')))
        # Seated pre-roll: first until the recorder holds a sample, then, with the controller
        # started, until it holds a command too (volatile readers only get what is published
        # after they matched; so every command answers a sample the recorder has).
        stamp_s = START_S - 2.0
        for topic, start_controller in (('/joint_states', True), ('/stim/command', False)):
            while not wait_for(lambda t=topic: _count(path, t) > 0, 0.05, poll_s=0.05):
                assert stamp_s < START_S, 'the recorder or the controller does not start'
                publish_sample(0, stamp_s)
                stamp_s += 1.0 / RATE_HZ
            if start_controller:
                controller = processes.enter_context(NodeProcess(
                    'fes_control', 'controller', env, ['--params-file', str(CONTROLLER_PARAMS),
                                                       '-p', 'use_sim_time:=true'],
                    log_path=str(output_dir / f'{name}_controller.log')))
        for i in range(SAMPLES):
            publish_sample(i, START_S + i / RATE_HZ, scripted=True)
            time.sleep(1.0 / RATE_HZ)       # pacing at about 100 Hz, not synchronisation
        # Seated post-roll until a command answering it reached the file.
        end_ns = int((START_S + SAMPLES / RATE_HZ) * 1e9)
        stamp_s = START_S + SAMPLES / RATE_HZ
        while not wait_for(lambda: _count(path, '/stim/command', end_ns) > 0, 0.05,
                           poll_s=0.05):
            publish_sample(SAMPLES - 1, stamp_s)
            stamp_s += 1.0 / RATE_HZ
            assert stamp_s < START_S + SAMPLES / RATE_HZ + 10.0, 'commands stopped'
        controller.stop()
        assert recorder.stop() == 0
    node.destroy_node()
    return path


@pytest.mark.graph
@pytest.mark.slow
def test_recorded_controller_session_replays_exactly(rclpy_context, ros_env, tmp_path) -> None:
    bag = record_session(rclpy_context, ros_env, tmp_path, 'synthetic')
    assert bag_reader.is_complete(str(bag))
    outcome = replay.run_replay(str(bag), output=str(tmp_path / 'replayed.mcap'))
    assert outcome.factory == replay.DEFAULT_FACTORY       # from the recorded node parameters
    assert outcome.comparison.matched >= SAMPLES // 2
    assert outcome.comparison.identical, open_loop.format_comparison(outcome.comparison)
    # The session is not trivial: the controller stimulated, in more than one phase.
    session = open_loop.load_session(str(bag))
    phases = {c.phase for c in session.commands if c.pulse_width_us.max() > 0.0}
    assert {Phase.STANDING_UP, Phase.STANDING} <= phases
    # In FAULT the commands came from the controller's timer; the fault on stim/state made
    # them zero. Replayed without the recorded stim/state, the fallback would hold the
    # standing pattern instead.
    fault = [c for c in session.commands if c.phase == Phase.FAULT]
    assert len(fault) > 10 and all(c.source == 'idle' and not c.pulse_width_us.any()
                                   for c in fault)
    assert outcome.comparison.matched == len(session.commands)
    session.stimulator = []
    controller = replay.load_factory(outcome.factory)(
        replay.recorded_controller(session.metadata)[1])
    blind = open_loop.compare(session.commands, open_loop.replay(session, controller))
    assert not blind.identical and blind.matched == len(session.commands)


def main(argv: List[str]) -> int:
    """Write the synthetic session to bags/ (or the directory given) as a fixture."""
    import rclpy
    from fes_common.domains import DomainLease
    from fes_common.testing import isolated_ros_environment
    output_dir = pathlib.Path(argv[0]) if argv else REPO / 'bags'
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    try:
        path = record_session(context, env, output_dir, FIXTURE)
    finally:
        rclpy.try_shutdown(context=context)
        lease.release()
    for log in output_dir.glob(f'{FIXTURE}_*.log'):
        log.unlink()
    outcome = replay.run_replay(str(path))
    print(f'{path}: {path.stat().st_size} bytes')
    print(open_loop.format_comparison(outcome.comparison))
    return 0 if outcome.comparison.identical else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
