"""
Closed-loop replay: a recorded session's requests re-enacted on the simulated patient.

The recording is written here: 9 s of samples and commands whose phases say when stand-up
(0.5 s) and sit-down (6.0 s) were requested, with the patient profile in its metadata.
"""

import math
import pathlib

from fes_common.parameter_files import node_parameters
from fes_recording.bag_writer import BagWriter
from fes_recording.replay import cli as replay
from fes_recording.replay import closed_loop, open_loop
from fes_recording.schemas import ros2msg_schema
from mcap_ros2._dynamic import serialize_dynamic
import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
CONTROLLERS = REPO / 'config' / 'controllers' / 'controllers.yaml'
PATIENT = REPO / 'config' / 'patients' / 'p1_paper002_female.yaml'
JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
# (first sample at 100 Hz, phase): SITTING, STANDING_UP, STANDING, BUCKLE1, BUCKLE2, SIT_DOWN.
TIMELINE = [(0, 0), (50, 1), (350, 2), (600, 3), (650, 4), (750, 5)]
SAMPLES = 900
SIT_DOWN_KNEE_RAD_S = 1.1           # knee velocity of the first SIT_DOWN sample


def phase_of(i: int) -> int:
    return [phase for first, phase in TIMELINE if first <= i][-1]


def write_session(path: pathlib.Path) -> None:
    writer = BagWriter(str(path))
    channels, encoders = {}, {}
    for topic, type_name in (('/joint_states', 'sensor_msgs/msg/JointState'),
                             ('/stim/command', 'fes_msgs/msg/StimulationCommand')):
        schema = ros2msg_schema(type_name)
        encoders[topic] = serialize_dynamic(type_name, schema)[type_name]
        channels[topic] = writer.add_channel(topic, type_name, schema, [])
    writer.add_metadata('patient', {'file': str(PATIENT), 'profile_yaml': PATIENT.read_text()})
    for i in range(SAMPLES):
        stamp_ns = 20_000_000_000 + i * 10_000_000
        stamp = {'sec': stamp_ns // 10**9, 'nanosec': stamp_ns % 10**9}
        velocity = SIT_DOWN_KNEE_RAD_S if i == 750 else 0.2
        writer.write(channels['/joint_states'], stamp_ns, encoders['/joint_states']({
            'header': {'stamp': stamp, 'frame_id': ''}, 'name': JOINTS,
            'position': [0.5, 1.0, 0.1, 0.5, 1.0, 0.1],
            'velocity': [0.0, velocity, 0.0, 0.0, velocity, 0.0], 'effort': []}))
        writer.write(channels['/stim/command'], stamp_ns + 1, encoders['/stim/command']({
            'header': {'stamp': stamp, 'frame_id': ''}, 'source': 'scripted',
            'phase': phase_of(i), 'sequence': i, 'pulse_width_us': [0.0] * 8,
            'current_ma': [0.0] * 8}))
    writer.close()


@pytest.fixture
def session(tmp_path) -> open_loop.Session:
    path = tmp_path / 'session.mcap'
    write_session(path)
    return open_loop.load_session(str(path))


def test_requests_and_recorded_outcome_come_from_the_recorded_phases(session) -> None:
    requests = closed_loop.requests_from_recording(session)
    assert [r for _, r in requests] == [closed_loop.REQUEST_STAND_UP,
                                        closed_loop.REQUEST_SIT_DOWN]
    assert [t for t, _ in requests] == pytest.approx([0.5, 6.0], abs=1e-9)
    recorded = closed_loop.recorded_outcome(session)
    assert recorded.knee_end_velocity_deg_s == {
        'left': pytest.approx(math.degrees(SIT_DOWN_KNEE_RAD_S)),
        'right': pytest.approx(math.degrees(SIT_DOWN_KNEE_RAD_S))}
    assert recorded.phase_entries_s[5] == pytest.approx(7.5, abs=1e-9)


def test_simulation_follows_the_recorded_requests_with_the_given_parameters(session) -> None:
    profile = replay.load_patient('recorded', session.metadata)[1]
    base = node_parameters(CONTROLLERS.read_text(), 'controller')
    outcomes = {strategy: closed_loop.simulate(session, {**base, 'sit_down_strategy': strategy},
                                               node_parameters(CONTROLLERS.read_text(),
                                                               'supervisor'), profile)
                for strategy in ('open_loop', 'onzoff')}
    for outcome in outcomes.values():
        # The simulated session was asked to stand up and sit down when the recorded one was.
        assert outcome.phase_entries_s[closed_loop.STANDING_UP] == pytest.approx(0.5, abs=0.011)
        assert outcome.phase_entries_s[closed_loop.BUCKLE1] == pytest.approx(6.0, abs=0.011)
        assert closed_loop.SIT_DOWN in outcome.phase_entries_s
        assert all(v is not None and math.isfinite(v)
                   for v in outcome.knee_end_velocity_deg_s.values())
    # The strategy parameter reached the simulated controller: the outcomes differ.
    assert (outcomes['open_loop'].knee_end_velocity_deg_s['left']
            != outcomes['onzoff'].knee_end_velocity_deg_s['left'])


def test_command_line_prints_recorded_and_simulated_figures(tmp_path, capsys) -> None:
    path = tmp_path / 'session.mcap'
    write_session(path)
    # The scripted commands are zeros, so the open-loop part differs (exit 1); the closed
    # loop is what this checks.
    assert replay.main([str(path), '--params', str(CONTROLLERS), '--closed-loop']) == 1
    out = capsys.readouterr().out
    assert f'closed loop on {PATIENT}' in out
    assert f'{math.degrees(SIT_DOWN_KNEE_RAD_S):8.2f} deg/s' in out
    assert replay.main([str(path), '--params', str(CONTROLLERS), '--closed-loop',
                        'no_such_patient']) == 2


def test_recorded_patient_falls_back_to_the_plant_parameters() -> None:
    plant = {'parameters:/plant': {'node': '/plant', 'parameters_yaml': (
        '/plant:\n  ros__parameters:\n    profile: p2_paper002_male\n')}}
    label, profile = replay.load_patient('recorded', plant)
    assert label == 'p2_paper002_male'
    assert profile.name == replay.load_patient('p2_paper002_male', {})[1].name
    with pytest.raises(LookupError):
        replay.load_patient('recorded', {})
