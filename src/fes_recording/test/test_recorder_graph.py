"""
The recorder node against a live graph: two independent readers, and SIGKILL mid-session.

Every message published in the test is decoded from the file, message by message, by the
``mcap`` reader with ``mcap_ros2`` and by ``rosbags`` (from the embedded schemas), and equals
what was published. A recorder killed with SIGKILL leaves a file whose
complete chunks are recovered, and what is lost is only the chunk that was open.
"""

import array
import math
import pathlib
import signal
import time
from typing import Dict, List, Optional

from builtin_interfaces.msg import Time
from fes_common.parameters import ParameterError
from fes_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import FootForce, Insoles, Phase, SensorHealth, SignalHealth
from fes_msgs.msg import StimulationCommand
from fes_recording import bag_reader, bag_recovery, rosbag2_metadata
from fes_recording.qos_metadata import profiles_from_yaml
from fes_recording.recorder_node import RecorderNode
import numpy
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

REPO = pathlib.Path(__file__).resolve().parents[3]
PATIENT = REPO / 'config' / 'patients' / 'p3_paper000.yaml'
JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
# Latched with a deep history: the recorder gets every message whenever it matches.
DEEP_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def plain(value: object) -> object:
    """Turn a message from rclpy, mcap_ros2 or rosbags into nested lists/dicts of numbers."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple, array.array, numpy.ndarray)):
        return [plain(item) for item in value]
    if isinstance(value, (numpy.generic,)):
        return value.item()
    return value


def decoded_like(reference: object, decoded: object) -> object:
    """Read ``decoded`` (any reader's object) with the field names of the rclpy ``reference``."""
    if hasattr(reference, 'get_fields_and_field_types'):
        return {name: decoded_like(getattr(reference, name), getattr(decoded, name))
                for name in reference.get_fields_and_field_types()}
    if isinstance(reference, (list, tuple, array.array, numpy.ndarray)):
        items = list(decoded)
        assert len(items) == len(reference)
        return [decoded_like(r, d) for r, d in zip(reference, items)]
    return plain(decoded)


def same(expected: object, actual: object) -> bool:
    """Exact equality of plain values, NaN equal to NaN."""
    if isinstance(expected, dict):
        return isinstance(actual, dict) and expected.keys() == actual.keys() and all(
            same(expected[k], actual[k]) for k in expected)
    if isinstance(expected, list):
        return isinstance(actual, list) and len(expected) == len(actual) and all(
            same(e, a) for e, a in zip(expected, actual))
    if isinstance(expected, float) and math.isnan(expected):
        return isinstance(actual, float) and math.isnan(actual)
    return expected == actual


def make_joint_state(i: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec = 10 + i // 100
    msg.header.stamp.nanosec = (i % 100) * 10_000_000
    msg.header.frame_id = 'body'
    msg.name = JOINTS
    msg.position = [0.01 * i + 0.1 * j for j in range(6)]
    msg.velocity = [-0.5 + 0.003 * i * j for j in range(6)]
    return msg


def make_command(i: int, source: str = 'onzoff') -> StimulationCommand:
    msg = StimulationCommand()
    msg.header.stamp.sec = 10 + i // 100
    msg.header.stamp.nanosec = (i % 100) * 10_000_000
    msg.source = source
    msg.phase = Phase.BUCKLE2
    msg.sequence = i
    msg.pulse_width_us = [float(i % 500) + 0.1 * c for c in range(8)]   # float32: rounded
    msg.current_ma = [110.0 if c % 4 != 3 else 0.0 for c in range(8)]
    return msg


def make_insoles(i: int) -> Insoles:
    msg = Insoles()
    msg.header.frame_id = 'foot'
    msg.left = FootForce(side='left', force_n=300.0 + i, cop_x_m=0.1, cop_y_m=float('nan'),
                         cell_forces_n=[100.0, 100.0 + i, 100.0])
    msg.right = FootForce(side='right', force_n=float('nan'), cop_x_m=0.11, cop_y_m=-0.01,
                          cell_forces_n=[])
    return msg


def make_health() -> SensorHealth:
    msg = SensorHealth(sensor='goniometer', healthy=False, frames_received=1234,
                       frames_corrupted=2, frames_dropped=1)
    msg.signals = [SignalHealth(name='knee_left', flags=SignalHealth.FLAG_STALE, age_s=0.25,
                                last_value=1.2),
                   SignalHealth(name='knee_right', flags=0, age_s=float('inf'),
                                last_value=float('nan'))]
    return msg


def read_with_mcap(path: str) -> Dict[str, List[object]]:
    """Decode every message with the mcap reader and the mcap_ros2 decoder factory."""
    topics: Dict[str, List[object]] = {}
    for topic, _, decoded in bag_reader.iter_decoded(path):
        topics.setdefault(topic, []).append(decoded)
    return topics


def read_with_rosbags(path: str) -> Dict[str, List[object]]:
    """Decode every message with rosbags, which builds its types from the embedded schemas."""
    topics: Dict[str, List[object]] = {}
    with AnyReader([pathlib.Path(path)]) as reader:
        for connection, _, raw in reader.messages():
            topics.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    return topics


def recorder_args(tmp_path: pathlib.Path, name: str, *extra: str) -> List[str]:
    return ['-p', f'output_dir:={tmp_path}', '-p', f'session_name:={name}',
            '-p', 'discovery_period_s:=0.05', *extra]


def assert_published_equal(published: Dict[str, List[object]],
                           decoded: Dict[str, List[object]], reader: str,
                           probes: Optional[Dict[str, object]] = None) -> None:
    """Assert each topic holds the published messages, after any leading handshake probes."""
    for topic, messages in published.items():
        got = decoded.get(topic, [])
        probe = (probes or {}).get(topic)
        while probe is not None and got and same(plain(probe), decoded_like(probe, got[0])):
            got = got[1:]
        assert len(got) == len(messages), f'{reader}: {topic} has {len(got)}/{len(messages)}'
        for index, (sent, read) in enumerate(zip(messages, got)):
            assert same(plain(sent), decoded_like(sent, read)), (
                f'{reader}: {topic}[{index}] differs: {plain(sent)} != {decoded_like(sent, read)}')


def _recorded_topics(path: pathlib.Path) -> Dict[str, int]:
    """Count the messages per topic already in a file being written."""
    counts: Dict[str, int] = {}
    with bag_reader.snapshot(str(path)) as copy:
        for message in bag_reader.iter_raw(copy) if copy else ():
            counts[message.topic] = counts.get(message.topic, 0) + 1
    return counts


def _probe(volatile: Dict[str, tuple], path: pathlib.Path) -> bool:
    """Publish one probe on each topic; return whether every topic has reached the file."""
    for publisher, probe in volatile.values():
        publisher.publish(probe)
    counts = _recorded_topics(path)
    return all(counts.get(topic, 0) > 0 for topic in volatile)


@pytest.mark.graph
def test_two_readers_decode_what_was_published(rclpy_context, ros_env, tmp_path) -> None:
    node = Node('rec_test_publisher', context=rclpy_context)
    # Parameters are asked for one node at a time; a node without parameter services is given
    # up on (after PARAMETER_QUERY_TIMEOUT_S) and does not hold up the others.
    second = Node('rec_test_second', context=rclpy_context,
                  parameter_overrides=[Parameter('gain', value=2.5)],
                  automatically_declare_parameters_from_overrides=True)
    mute = Node('rec_test_mute', context=rclpy_context, start_parameter_services=False)
    phase_pub = node.create_publisher(Phase, 'phase', LATCHED_QOS)
    health_pub = node.create_publisher(SensorHealth, 'sensors/health', LATCHED_QOS)
    # Latched state published before the recorder exists must still be recorded.
    phase = Phase(phase=Phase.STANDING, previous_phase=Phase.STANDING_UP, reason='upright')
    phase_pub.publish(phase)
    health = make_health()
    health_pub.publish(health)
    joints_pub = node.create_publisher(JointState, 'joint_states', SENSOR_QOS)
    command_pub = node.create_publisher(StimulationCommand, 'stim/command', COMMAND_QOS)
    insoles_pub = node.create_publisher(Insoles, 'insoles', SENSOR_QOS)
    excluded_pub = node.create_publisher(String, 'excluded/chatter', COMMAND_QOS)
    args = recorder_args(tmp_path, 'readers', '-p', 'exclude_regex:=["/excluded/.*"]',
                         '-p', 'chunk_interval_s:=0.05',
                         '-p', f'patient_profile_file:={PATIENT}')
    log = str(tmp_path / 'recorder.log')
    path = tmp_path / 'readers.mcap'
    volatile = {'/joint_states': (joints_pub, make_joint_state(999)),
                '/stim/command': (command_pub, make_command(999, source='probe')),
                '/insoles': (insoles_pub, make_insoles(999))}
    with SpinningExecutor(rclpy_context, [node, second, mute]), \
            NodeProcess('fes_recording', 'recorder', ros_env, args, log_path=log) as recorder:
        # A volatile reader takes only what is published after it has matched the writer, and
        # only the reader knows when: publish probes until each topic has one in the file.
        assert wait_for(lambda: _probe(volatile, path), 20.0, poll_s=0.05), \
            pathlib.Path(log).read_text()
        published: Dict[str, List[object]] = {'/phase': [phase], '/sensors/health': [health],
                                              '/joint_states': [], '/stim/command': [],
                                              '/insoles': []}
        for i in range(60):
            for topic, (publisher, _) in volatile.items():
                message = {'/joint_states': make_joint_state, '/stim/command': make_command,
                           '/insoles': make_insoles}[topic](i)
                publisher.publish(message)
                published[topic].append(message)
            excluded_pub.publish(String(data=f'not recorded {i}'))
        # A topic that appears late, after recording has started, is discovered and recorded
        # (latched, so that its messages reach the recorder whenever it matches).
        late_pub = node.create_publisher(String, 'late/topic', LATE_QOS)
        published['/late/topic'] = [String(data='late but recorded'), String(data='')]
        for message in published['/late/topic']:
            late_pub.publish(message)
        assert wait_for(lambda: _recorded_topics(path).get('/late/topic', 0) == 2, 20.0,
                        poll_s=0.05)
        # The recorder asks every node for its parameters and records them as metadata.
        wanted = {'parameters:/rec_test_publisher', 'parameters:/rec_test_second'}
        assert wait_for(lambda: wanted <= set(_metadata_names(path)), 20.0, poll_s=0.1)
        assert wait_for(lambda: 'parameters of /rec_test_mute not recorded' in
                        pathlib.Path(log).read_text(), 20.0, poll_s=0.1)
        recorder.process.send_signal(signal.SIGTERM)
        assert recorder.process.wait(timeout=10.0) == 0
    path = str(path)
    assert bag_reader.is_complete(path), pathlib.Path(log).read_text()
    probes = {topic: message for topic, (_, message) in volatile.items()}
    assert_published_equal(published, read_with_mcap(path), 'mcap+mcap_ros2', probes)
    assert_published_equal(published, read_with_rosbags(path), 'rosbags', probes)

    channels = bag_reader.read_channels(path)
    assert not any(topic.startswith('/excluded') for topic in channels)
    assert channels['/stim/command'].type_name == 'fes_msgs/msg/StimulationCommand'
    for topic, qos in (('/stim/command', COMMAND_QOS), ('/phase', LATCHED_QOS),
                       ('/joint_states', SENSOR_QOS)):
        (offered,) = profiles_from_yaml(channels[topic].metadata['offered_qos_profiles'])
        assert offered['reliability'] == qos.reliability.name.lower()
        assert offered['durability'] == qos.durability.name.lower()
        # Discovery does not carry history and depth (rosbag2 records the same 'unknown', 0).
    # The type hash the publisher announced is kept with the channel (as rosbag2 Jazzy does).
    (info,) = node.get_publishers_info_by_topic('/stim/command')
    assert channels['/stim/command'].metadata['topic_type_hash'] == str(info.topic_type_hash)
    assert str(info.topic_type_hash).startswith('RIHS01_')
    metadata = bag_reader.read_metadata(path)
    assert metadata['session']['session_name'] == 'readers'
    assert len(metadata['session']['git_revision']) in (40, len('unknown'))
    assert 'use_sim_time: false' in metadata['parameters:/rec_test_publisher']['parameters_yaml']
    assert 'gain: 2.5' in metadata['parameters:/rec_test_second']['parameters_yaml']
    assert 'parameters:/rec_test_mute' not in metadata
    assert metadata['patient']['profile_yaml'] == PATIENT.read_text()
    # The rosbag2 record (what ros2 bag info reads) counts what the file holds, per topic.
    bag_info = rosbag2_metadata.parse_record(metadata['rosbag2'])
    decoded = read_with_mcap(path)
    counted = {t['topic_metadata']['name']: t['message_count']
               for t in bag_info['topics_with_message_count']}
    assert {topic: n for topic, n in counted.items() if n} == {
        topic: len(messages) for topic, messages in decoded.items()}
    assert set(counted) == set(channels)
    for each in (node, second, mute):
        each.destroy_node()


def _metadata_names(path: pathlib.Path) -> List[str]:
    """Names of the metadata records already in a file being written."""
    with bag_reader.snapshot(str(path)) as copy:
        return list(bag_reader.read_metadata(copy)) if copy else []


@pytest.mark.graph
def test_sigkill_loses_at_most_the_open_chunk(rclpy_context, ros_env, tmp_path) -> None:
    chunk_bytes = 2000
    node = Node('rec_kill_publisher', context=rclpy_context)
    publisher = node.create_publisher(StimulationCommand, 'stim/command', DEEP_LATCHED)
    # Chunks close on size only (the time bound is a minute), so the chunk boundaries are known.
    args = recorder_args(tmp_path, 'killed', '-p', f'chunk_size_bytes:={chunk_bytes}',
                         '-p', 'chunk_interval_s:=60.0', '-p', 'include_regex:=["/stim/.*"]')
    path = tmp_path / 'killed.mcap'
    recovered = str(tmp_path / 'recovered.mcap')
    with NodeProcess('fes_recording', 'recorder', ros_env, args,
                     log_path=str(tmp_path / 'recorder.log')) as recorder:
        assert wait_for(lambda: publisher.get_subscription_count() >= 1, 20.0)
        sent = [make_command(i) for i in range(173)]
        for message in sent:
            publisher.publish(message)
        # Every message has the same CDR size s, so a chunk closes after M = ceil(2000 / s)
        # messages: 173 messages make K = 173 // M full chunks, and 173 - K*M stay open.
        size = _first_message_size(path)
        per_chunk = -(-chunk_bytes // size)
        full = (len(sent) // per_chunk) * per_chunk
        assert 0 < len(sent) - full < per_chunk, 'the test needs an open, non-empty chunk'
        assert wait_for(lambda: sum(_recorded_topics(path).values()) >= full, 10.0,
                        poll_s=0.1)
        recorder.process.send_signal(signal.SIGKILL)
        recorder.process.wait(timeout=10.0)
        assert recorder.process.returncode == -signal.SIGKILL
    assert not bag_reader.is_complete(str(path))       # no footer: it really was cut
    report = bag_recovery.recover(str(path), recovered)
    assert not report.complete
    assert report.messages == full                      # everything but the open chunk
    assert len(sent) - report.messages < per_chunk      # lost: less than one chunk
    # The recovered file is a standard ros2 MCAP: both readers decode the kept messages.
    kept = {'/stim/command': sent[:full]}
    assert_published_equal(kept, read_with_mcap(recovered), 'mcap+mcap_ros2')
    assert_published_equal(kept, read_with_rosbags(recovered), 'rosbags')
    assert 'session' in bag_reader.read_metadata(recovered)
    node.destroy_node()


def _first_message_size(path: pathlib.Path) -> int:
    """Wait for the first chunk to reach the file and return the CDR size of its messages."""
    assert wait_for(lambda: _recorded_topics(path), 10.0, poll_s=0.1)
    with bag_reader.snapshot(str(path)) as copy:
        sizes = {len(m.data) for m in bag_reader.iter_raw(copy)}
    assert len(sizes) == 1
    return sizes.pop()


def test_bad_parameters_fail_at_start_with_their_names(rclpy_context, tmp_path) -> None:
    for value, name in ((str(tmp_path / 'none.yaml'), 'patient_profile_file'),
                        (['(unclosed'], 'include_regex'), ('bzip2', 'compression'),
                        (100, 'max_bag_size')):
        overrides = [Parameter('output_dir', value=str(tmp_path)),
                     Parameter('session_name', value=name), Parameter(name, value=value)]
        with pytest.raises(ParameterError, match=f"parameter '{name}"):
            RecorderNode(context=rclpy_context, parameter_overrides=overrides)
        assert not (tmp_path / f'{name}.mcap').exists()


@pytest.mark.graph
def test_on_sim_time_log_times_are_dated_and_long_sessions_split(
        rclpy_context, ros_env, tmp_path) -> None:
    node = Node('rec_sim_publisher', context=rclpy_context)
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    args = recorder_args(tmp_path, 'sim', '-p', 'use_sim_time:=true',
                         '-p', 'chunk_interval_s:=0.05', '-p', 'include_regex:=["/sim/.*"]',
                         '-p', 'max_bag_duration:=1.0')
    bag = tmp_path / 'sim'
    started_s = time.time()
    with NodeProcess('fes_recording', 'recorder', ros_env, args,
                     log_path=str(tmp_path / 'recorder.log')) as recorder:
        # Sim time stands still at 1000 s; discovery and flushing run on wall time, so a
        # topic created meanwhile is found and its messages reach the file. The recorder
        # hears the clock first: a message taken before it would be logged at sim time 0
        # (and the next one, at 1000 s, would start a second file).
        assert wait_for(lambda: node.count_subscribers('/clock') >= 1, 20.0)
        for _ in range(10):
            clock_pub.publish(Clock(clock=Time(sec=1000)))
            time.sleep(0.05)
        late = node.create_publisher(String, 'sim/late', DEEP_LATCHED)

        def recorded_while_paused() -> bool:
            clock_pub.publish(Clock(clock=Time(sec=1000)))
            late.publish(String(data='while paused'))
            with bag_reader.snapshot(str(bag / 'sim_0.mcap')) as copy:
                return copy is not None and any(
                    m.log_time_ns % 10**9 == 0 for m in bag_reader.iter_raw(copy))
        assert wait_for(recorded_while_paused, 20.0, poll_s=0.1)
        # Then the clock moves on: a file holds at most 1 s of log time. Each time is sent
        # several times before the message: the recorder takes /clock best effort (rclpy's
        # time source), and one lost time would log the message at the previous one.
        for clock_ns in (1000_500_000_000, 1001_200_000_000, 1002_400_000_000):
            for _ in range(6):
                clock_pub.publish(Clock(clock=Time(sec=clock_ns // 10**9,
                                                   nanosec=clock_ns % 10**9)))
                time.sleep(0.05)
            late.publish(String(data=f'at {clock_ns}'))
            time.sleep(0.1)
        assert wait_for(lambda: (bag / 'sim_2.mcap').exists(), 10.0)
        time.sleep(0.3)
        assert recorder.stop() == 0
    offset = int(bag_reader.read_metadata(str(bag))['session']['log_time_offset_ns'])
    # The offset is the wall-clock start of the recorder, whole seconds: tools show the date.
    assert offset % 10**9 == 0 and started_s - 1 <= offset * 1e-9 <= time.time()
    files = bag_reader.bag_files(str(bag))
    assert [pathlib.Path(f).name for f in files] == ['sim_0.mcap', 'sim_1.mcap', 'sim_2.mcap']
    logged = [{m.log_time_ns - offset for m in bag_reader.iter_raw(f)} for f in files]
    # Before its first /clock message a node's sim time is 0; then the sim times published.
    assert logged[0] <= {0, 1000 * 10**9, 1000_500_000_000} and 1000 * 10**9 in logged[0]
    assert logged[1:] == [{1001_200_000_000}, {1002_400_000_000}]
    assert (bag / 'metadata.yaml').exists()
    with AnyReader([bag]) as reader:
        assert reader.message_count == sum(len(list(bag_reader.iter_raw(f))) for f in files)
    assert bag_reader.read_metadata(str(bag))['session']['clock'] == 'sim'
    node.destroy_node()
