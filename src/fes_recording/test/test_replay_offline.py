"""
Offline replay on a synthetic recording whose commands follow a formula computed in the test.

The recording is written with the recorder's own BagWriter (no ROS graph needed), its commands
computed here by hand from the inputs, and a small stateful controller defined here is replayed
over it: with the recorded parameters it must reproduce every command exactly; with another
gain the per-channel differences must be the ones computed here.
"""

import pathlib
import sys
import types
from typing import Dict, Mapping

from fes_recording import bag_reader
from fes_recording.bag_writer import BagWriter
from fes_recording.replay import cli as replay
from fes_recording.replay import open_loop
from fes_recording.schemas import ros2msg_schema
from mcap_ros2._dynamic import serialize_dynamic
import numpy as np
import pytest
from rosbags.highlevel import AnyReader

JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
STANDING, BUCKLE1, BUCKLE2, STANDING_UP = 2, 3, 4, 1     # fes_msgs/Phase constants
RATE_HZ = 100
N_SAMPLES = 300
DROPPED_EVERY = 7           # every 7th sample never reached the controller node
PHASES = [(0, STANDING, STANDING_UP), (100, BUCKLE1, STANDING), (200, BUCKLE2, BUCKLE1)]
GAIN = 100.0
QOS = [{'history': 'unknown', 'depth': 0, 'reliability': 'reliable', 'durability': 'volatile',
        'deadline_ns': 0, 'lifespan_ns': 0, 'liveliness': 'automatic',
        'liveliness_lease_duration_ns': 0, 'avoid_ros_namespace_conventions': False}]


class CountingController:
    """A stateful controller: knee-proportional quadriceps, a step counter, the phase."""

    name = 'counting'

    def __init__(self, gain: float) -> None:
        self.gain = gain
        self.reset()

    def reset(self) -> None:
        self.steps = 0
        self.phase = self.previous = 0

    def set_phase(self, phase: int, previous_phase: int) -> None:
        self.phase, self.previous = phase, previous_phase

    def step(self, t_s: float, angles: Mapping[str, float], velocities: Mapping[str, float]):
        self.steps += 1
        pulse_width, current = np.zeros(8), np.zeros(8)
        pulse_width[0] = 200.0 + self.gain * angles['knee_left']
        pulse_width[4] = 200.0 + self.gain * angles['knee_right'] + velocities['knee_right']
        pulse_width[1] = self.steps
        pulse_width[2] = 10.0 * self.phase + t_s
        current[0] = current[4] = 110.0
        current[3] = 10.0 * self.previous
        return pulse_width, current


def knee(i: int) -> float:
    return 0.2 + 1.2 * i / N_SAMPLES


def phase_at(i: int):
    return [(p, q) for start, p, q in PHASES if start <= i][-1]


def expected_command(i: int, steps: int, gain: float = GAIN, lag: int = 0):
    """Compute the command for sample i by the formula (not by the controller class)."""
    t_s = 5.0 + i / RATE_HZ
    phase, previous = phase_at(max(i - lag, 0))
    pulse_width = [200.0 + gain * knee(i), steps, 10.0 * phase + t_s, 0.0,
                   200.0 + gain * (knee(i) * 0.9) + 0.4, 0.0, 0.0, 0.0]
    current = [110.0, 0.0, 0.0, 10.0 * previous, 110.0, 0.0, 0.0, 0.0]
    return phase, pulse_width, current


def stamp(i: int) -> Dict[str, int]:
    total_ns = 5_000_000_000 + i * 10_000_000
    return {'sec': total_ns // 1_000_000_000, 'nanosec': total_ns % 1_000_000_000}


def write_session(path: pathlib.Path, gain: float = GAIN, with_controller: bool = True,
                  lag: int = 0) -> int:
    """
    Write the synthetic session; return the number of recorded commands.

    With ``lag``, the controller node took each phase change ``lag`` samples after the
    recorder did (the two nodes' arrival orders disagree).
    """
    encoders = {}
    writer = BagWriter(str(path), chunk_size_bytes=4096)
    channels = {}
    for topic, type_name in (('/joint_states', 'sensor_msgs/msg/JointState'),
                             ('/phase', 'fes_msgs/msg/Phase'),
                             ('/stim/command', 'fes_msgs/msg/StimulationCommand')):
        schema = ros2msg_schema(type_name)
        encoders[topic] = serialize_dynamic(type_name, schema)[type_name]
        channels[topic] = writer.add_channel(topic, type_name, schema, QOS)
    if with_controller:
        writer.add_metadata('controller', {
            'factory': 'replay_test_controllers:counting',
            'parameters_yaml': f'controller:\n  ros__parameters:\n    gain: {gain}\n'})
    commands = 0
    for i in range(N_SAMPLES):
        log_ns = 5_000_000_000 + i * 10_000_000 + 1_000_000
        for start, phase, previous in PHASES:
            if start == i:      # the supervisor's answer to this sample arrives after it
                writer.write(channels['/phase'], log_ns + 300_000, encoders['/phase'](
                    {'header': {'stamp': stamp(i), 'frame_id': ''}, 'phase': phase,
                     'previous_phase': previous, 'reason': 'scripted'}))
        knees = [knee(i), knee(i) * 0.9]
        writer.write(channels['/joint_states'], log_ns, encoders['/joint_states']({
            'header': {'stamp': stamp(i), 'frame_id': 'body'}, 'name': JOINTS,
            'position': [0.1, knees[0], 0.0, 0.1, knees[1], 0.0],
            'velocity': [0.0, 0.4, 0.0, 0.0, 0.4, 0.0], 'effort': []}))
        if i % DROPPED_EVERY == 3:
            continue
        commands += 1
        phase, pulse_width, current = expected_command(i, commands, gain, lag)
        writer.write(channels['/stim/command'], log_ns + 500_000, encoders['/stim/command']({
            'header': {'stamp': stamp(i), 'frame_id': ''}, 'source': 'counting',
            'phase': phase, 'sequence': commands, 'pulse_width_us': pulse_width,
            'current_ma': current}))
    writer.close()
    return commands


@pytest.fixture
def factory_module(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make the test controller importable as replay_test_controllers:counting."""
    module = types.ModuleType('replay_test_controllers')
    module.counting = lambda parameters: CountingController(float(parameters['gain']))
    monkeypatch.setitem(sys.modules, 'replay_test_controllers', module)


def test_recorded_controller_reproduces_every_command(tmp_path, factory_module) -> None:
    bag = tmp_path / 'session.mcap'
    recorded = write_session(bag)
    out = tmp_path / 'replayed.mcap'
    outcome = replay.run_replay(str(bag), output=str(out))
    assert outcome.factory == 'replay_test_controllers:counting'
    assert outcome.commands == recorded
    assert outcome.comparison.matched == recorded
    assert outcome.comparison.identical, open_loop.format_comparison(outcome.comparison)
    # The new MCAP has the recomputed commands on /stim/command, the recorded ones beside.
    session = open_loop.load_session(str(out))
    original = open_loop.load_session(str(bag))
    assert [c.stamp_ns for c in session.commands] == [c.stamp_ns for c in original.commands]
    for new, old in zip(session.commands, original.commands):
        assert np.array_equal(new.pulse_width_us, old.pulse_width_us)
        assert np.array_equal(new.current_ma, old.current_ma)
    topics = {topic for topic, _, _ in bag_reader.iter_decoded(str(out))}
    assert topics == {'/joint_states', '/phase', '/stim/command', '/recorded/stim/command'}
    with AnyReader([out]) as reader:        # rosbags reads the replay output too
        assert sum(1 for _ in reader.messages()) == N_SAMPLES + 2 * recorded + len(PHASES)
    assert bag_reader.read_metadata(str(out))['replay']['identical'] == 'true'


def test_other_parameters_give_the_differences_computed_by_hand(tmp_path,
                                                                factory_module) -> None:
    bag = tmp_path / 'session.mcap'
    write_session(bag)
    params = tmp_path / 'other.yaml'
    params.write_text('/**:\n  ros__parameters:\n    gain: 120.0\n')
    outcome = replay.run_replay(str(bag), parameter_files=[str(params)])
    answered = [i for i in range(N_SAMPLES) if i % DROPPED_EVERY != 3]
    f32 = np.float32
    left = [abs(float(f32(200.0 + 120.0 * knee(i))) - float(f32(200.0 + 100.0 * knee(i))))
            for i in answered]
    right = [abs(float(f32(200.0 + 120.0 * (knee(i) * 0.9) + 0.4))
                 - float(f32(200.0 + 100.0 * (knee(i) * 0.9) + 0.4))) for i in answered]
    channels = outcome.comparison.channels
    assert not outcome.comparison.identical
    assert channels[0].max_abs_pulse_width_us == pytest.approx(max(left), abs=0.0)
    assert channels[4].max_abs_pulse_width_us == pytest.approx(max(right), abs=0.0)
    assert channels[0].differing == len(answered)
    assert [c.differing for c in channels[1:4] + channels[5:]] == [0] * 6
    assert outcome.comparison.phase_mismatches == 0


def test_every_sample_mode_steps_the_dropped_samples_too(tmp_path, factory_module) -> None:
    bag = tmp_path / 'session.mcap'
    recorded = write_session(bag)
    outcome = replay.run_replay(str(bag), all_samples=True)
    assert outcome.commands == N_SAMPLES
    assert outcome.comparison.recomputed_only == N_SAMPLES - recorded
    # The step counter (channel 2) now counts the dropped samples: only the first commands,
    # before the first dropped sample (i = 3), still match.
    assert outcome.comparison.channels[1].differing == recorded - 3


def test_command_line_exit_codes(tmp_path, factory_module, capsys) -> None:
    bag = tmp_path / 'session.mcap'
    write_session(bag)
    assert replay.main([str(bag)]) == 0
    assert 'IDENTICAL' in capsys.readouterr().out
    params = tmp_path / 'other.yaml'
    params.write_text('controller:\n  ros__parameters:\n    gain: 90.0\n')
    assert replay.main([str(bag), '--params', str(params)]) == 1
    bare = tmp_path / 'bare.mcap'
    write_session(bare, with_controller=False)
    assert replay.main([str(bare)]) == 2
    assert 'names no controller' in capsys.readouterr().err
    assert replay.main([str(tmp_path / 'missing.mcap')]) == 2


def test_parameter_files_merge_like_rcl() -> None:
    from fes_common.parameter_files import node_parameters
    text = ('/**:\n  ros__parameters:\n    a: 1\n    g:\n      x: 2\n'
            'controller:\n  ros__parameters:\n    a: 3\n'
            'other:\n  ros__parameters:\n    a: 4\n')
    assert node_parameters(text, 'controller') == {'a': 3, 'g.x': 2}
    assert node_parameters(text, '/ns/other') == {'a': 4, 'g.x': 2}
    with pytest.raises(ValueError):
        node_parameters('- 1\n', 'controller')


def test_the_phase_the_command_names_wins_over_arrival_order(tmp_path, factory_module) -> None:
    bag = tmp_path / 'late.mcap'
    write_session(bag, lag=2)
    outcome = replay.run_replay(str(bag))
    assert outcome.comparison.identical, open_loop.format_comparison(outcome.comparison)


def test_commands_without_recorded_input_are_counted_not_compared() -> None:
    def command(stamp: int) -> open_loop.Command:
        return open_loop.Command(stamp, stamp, 2, 'x', np.zeros(8, np.float32),
                                 np.zeros(8, np.float32))
    recorded = [command(1), command(2), command(3)]
    recomputed = [command(1), command(2)]
    # Sample 3 never reached the recorder: its command cannot be replayed.
    lost_input = open_loop.compare(recorded, recomputed, {1, 2})
    assert (lost_input.unanswerable, lost_input.recorded_only) == (1, 0)
    assert lost_input.identical
    # Sample 3 was recorded but the replay produced nothing for it: a real difference.
    missed = open_loop.compare(recorded, recomputed, {1, 2, 3})
    assert (missed.unanswerable, missed.recorded_only) == (0, 1)
    assert not missed.identical
    assert not open_loop.compare([], [], set()).identical      # nothing compared: no claim


FAULT, DEVICE_FAULT, DEVICE_READY = 6, 4, 2      # fes_msgs/Phase, StimulatorState constants
BLOCKED = range(110, 160)       # samples after which stim/state reports a device fault
FAULT_FROM = 120                # the supervisor's FAULT (after STANDING) from this sample


class FaultAwareController:
    """Knee-proportional outside FAULT; in FAULT a level that the stimulator state decides."""

    name = 'fault_aware'

    def reset(self) -> None:
        self.phase, self.blocked = 0, False

    def set_phase(self, phase: int, previous_phase: int, stimulator_blocked: bool = False):
        self.phase, self.blocked = phase, stimulator_blocked

    def step(self, t_s: float, angles: Mapping[str, float], velocities: Mapping[str, float]):
        pulse_width, current = np.zeros(8), np.zeros(8)
        if self.phase == FAULT:
            pulse_width[1] = 0.0 if self.blocked else 50.0 + (t_s % 1.0) * 10.0
            pulse_width[2] = 1.0 if np.isnan(angles['knee_left']) else 0.0
        else:
            pulse_width[0] = 100.0 * angles['knee_left']
        return pulse_width, current


def expected_fault_session(i: int):
    """Return the command of sample i, computed here: (phase, pulse widths)."""
    t_s = 5.0 + i / RATE_HZ
    if i < FAULT_FROM:
        return STANDING, [100.0 * knee(i)] + [0.0] * 7
    blocked = i in BLOCKED
    return FAULT, [0.0, 0.0 if blocked else 50.0 + (t_s % 1.0) * 10.0, 1.0] + [0.0] * 5


def write_fault_session(path: pathlib.Path) -> int:
    """Write a lockstep-like session: in FAULT, timer commands stamped at sample stamps."""
    encoders, channels = {}, {}
    writer = BagWriter(str(path), chunk_size_bytes=4096)
    for topic, type_name in (('/joint_states', 'sensor_msgs/msg/JointState'),
                             ('/phase', 'fes_msgs/msg/Phase'),
                             ('/stim/state', 'fes_msgs/msg/StimulatorState'),
                             ('/stim/command', 'fes_msgs/msg/StimulationCommand')):
        schema = ros2msg_schema(type_name)
        encoders[topic] = serialize_dynamic(type_name, schema)[type_name]
        channels[topic] = writer.add_channel(topic, type_name, schema, QOS)
    writer.add_metadata('controller', {'factory': 'replay_test_controllers:fault_aware',
                                       'parameters_yaml': ''})
    commands = 0
    for i in range(200):
        log_ns = 5_000_000_000 + i * 10_000_000 + 1_000_000
        if i == 0 or i == FAULT_FROM:
            phase, previous = (STANDING, STANDING_UP) if i == 0 else (FAULT, STANDING)
            writer.write(channels['/phase'], log_ns + 300_000, encoders['/phase'](
                {'header': {'stamp': stamp(i), 'frame_id': ''}, 'phase': phase,
                 'previous_phase': previous, 'reason': 'scripted'}))
        if i % 2 == 0:      # every update period, and before the sample it follows
            writer.write(channels['/stim/state'], log_ns - 200_000, encoders['/stim/state']({
                'header': {'stamp': stamp(i), 'frame_id': ''}, 'protocol': 'sciencemode2',
                'port': '', 'device_state': DEVICE_FAULT if i in BLOCKED else DEVICE_READY,
                'envelope_state': 1, 'armed': True, 'pulse_width_us': [0.0] * 8,
                'current_ma': [0.0] * 8, 'current_density_ma_cm2': [0.0] * 8,
                'last_command_source': '', 'last_command_phase': 0, 'last_command_sequence': 0,
                'command_age_s': 0.0, 'fault': '', 'commands_received': 0,
                'commands_rejected': 0, 'values_clamped': 0, 'nonfinite_values': 0,
                'crc_errors': 0, 'missing_acks': 0, 'device_errors': 0, 'reconnects': 0,
                'packets_sent': 0}))
        writer.write(channels['/joint_states'], log_ns, encoders['/joint_states']({
            'header': {'stamp': stamp(i), 'frame_id': 'body'}, 'name': JOINTS,
            'position': [0.1, knee(i), 0.0, 0.1, knee(i), 0.0],
            'velocity': [0.0] * 6, 'effort': []}))
        if i >= FAULT_FROM and i % 2:
            continue            # the FAULT timer runs at half the sample rate
        phase, pulse_width = expected_fault_session(i)
        commands += 1
        writer.write(channels['/stim/command'], log_ns + 500_000, encoders['/stim/command']({
            'header': {'stamp': stamp(i), 'frame_id': ''}, 'source': 'fault_aware',
            'phase': phase, 'sequence': commands, 'pulse_width_us': pulse_width,
            'current_ma': [0.0] * 8}))
    writer.close()
    return commands


def test_stimulator_faults_and_fault_timer_commands_replay_exactly(tmp_path,
                                                                   monkeypatch) -> None:
    module = types.ModuleType('replay_test_controllers')
    module.fault_aware = lambda parameters: FaultAwareController()
    monkeypatch.setitem(sys.modules, 'replay_test_controllers', module)
    bag = tmp_path / 'fault.mcap'
    recorded = write_fault_session(bag)
    session = open_loop.load_session(str(bag))
    # Only the changes of whether the stimulator blocks output are kept, in order.
    assert [(c.blocked, c.log_ns) for c in session.stimulator] == [
        (True, 5_000_000_000 + 110 * 10_000_000 + 800_000),
        (False, 5_000_000_000 + 160 * 10_000_000 + 800_000)]
    outcome = replay.run_replay(str(bag))
    assert outcome.comparison.matched == recorded == 120 + 40
    assert outcome.comparison.identical, open_loop.format_comparison(outcome.comparison)
    # Without the stimulator state the fallback level would be wrong while it was blocked.
    session.stimulator = []
    blind = open_loop.compare(session.commands,
                              open_loop.replay(session, FaultAwareController()))
    assert blind.channels[1].differing == len([i for i in BLOCKED if i >= FAULT_FROM
                                               and i % 2 == 0])


def test_samples_sharing_a_stamp_are_answered_in_arrival_order() -> None:
    # A stalled real-time graph: three samples with one stamp, each answered in turn.
    def sample(log_ns: int, stamp: int, knee_rad: float) -> open_loop.Sample:
        angles = {'knee_left': knee_rad, 'knee_right': knee_rad}
        return open_loop.Sample(log_ns, stamp, stamp * 1e-9, angles, dict.fromkeys(angles, 0.0))

    def command(log_ns: int, stamp: int, knee_rad: float, steps: int) -> open_loop.Command:
        width = np.zeros(8, np.float32)
        width[0], width[1] = 200.0 + GAIN * knee_rad, steps
        width[4], width[2] = 200.0 + GAIN * knee_rad, 10.0 * STANDING + stamp * 1e-9
        current = np.zeros(8, np.float32)
        current[0] = current[4] = 110.0
        current[3] = 10.0 * STANDING_UP
        return open_loop.Command(log_ns, stamp, STANDING, 'counting', width, current)
    knees = [0.5, 0.6, 0.7, 0.8]
    stamps = [10**9, 10**9, 10**9, 2 * 10**9]
    samples = [sample(i * 10, s, k) for i, (s, k) in enumerate(zip(stamps, knees))]
    phases = [open_loop.PhaseChange(0, STANDING, STANDING_UP)]
    commands = [command(i * 10 + 5, s, k, i + 1) for i, (s, k) in enumerate(zip(stamps, knees))]
    session = open_loop.Session(samples, phases, commands, {})
    recomputed = open_loop.replay(session, CountingController(GAIN))
    outcome = open_loop.compare(commands, recomputed, [s.stamp_ns for s in samples])
    assert outcome.identical and outcome.matched == 4 and outcome.ambiguous == 0
    # The controller node missed the second sample: which one it answered is not known.
    session.commands = [commands[0], command(25, 10**9, 0.7, 2)]
    outcome = open_loop.compare(session.commands, open_loop.replay(
        session, CountingController(GAIN)), [s.stamp_ns for s in samples])
    assert outcome.ambiguous == 2 and not outcome.identical
    assert 'which of them the controller node answered is not known' in \
        open_loop.format_comparison(outcome)
