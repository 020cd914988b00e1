"""Unit tests of the recording package: schemas, QoS metadata, filters, chunks."""

import pathlib

from fes_recording import bag_reader, bag_recovery
from fes_recording.bag_writer import BagWriter
from fes_recording.qos_metadata import profiles_from_yaml, profiles_to_yaml
from fes_recording.schemas import dependencies, ros2msg_schema, SchemaError
from fes_recording.session_info import default_session_name, session_path
from fes_recording.topic_filter import TopicFilter
from mcap.reader import make_reader
from mcap_ros2._dynamic import generate_dynamic
import pytest
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import get_types_from_msg

SEP = '=' * 80
QOS = {'history': 'keep_last', 'depth': 7, 'reliability': 'reliable',
       'durability': 'transient_local', 'deadline_ns': 9223372036854775807,
       'lifespan_ns': 1_500_000_000, 'liveliness': 'automatic',
       'liveliness_lease_duration_ns': 0, 'avoid_ros_namespace_conventions': False}


def test_dependencies_of_a_msg_text() -> None:
    text = ('# a comment: pkg/NotAType x\n'
            'uint8 LIMIT=3\n'
            'uint8 OTHER = 4  # constants are primitive\n'
            'std_msgs/Header header\n'
            'Inner[] items        # same package\n'
            'Inner[<=2] bounded\n'
            'string<=5 short\n'
            'float32[8] widths\n'
            'geometry_msgs/Vector3 v 0\n')
    assert dependencies(text, 'pkg') == ['std_msgs/Header', 'pkg/Inner', 'geometry_msgs/Vector3']


def test_schema_text_lists_each_dependency_once_after_the_type() -> None:
    files = {('a', 'Top'): 'a/Mid m\nb/Leaf l\n', ('a', 'Mid'): 'b/Leaf l\nint8 x\n',
             ('b', 'Leaf'): 'float64 y\n'}
    text = ros2msg_schema('a/msg/Top', lambda pkg, name: files[(pkg, name)])
    assert text == ('a/Mid m\nb/Leaf l\n'
                    f'{SEP}\nMSG: a/Mid\nb/Leaf l\nint8 x\n'
                    f'{SEP}\nMSG: b/Leaf\nfloat64 y\n')
    with pytest.raises(SchemaError):
        ros2msg_schema('a/msg/Missing', lambda pkg, name: files[(pkg, name)]
                       if (pkg, name) in files else (_ for _ in ()).throw(SchemaError(name)))


def test_installed_schema_parses_in_both_readers() -> None:
    text = ros2msg_schema('fes_msgs/msg/Insoles')
    assert text.count('\nMSG: ') == 3        # FootForce, std_msgs/Header, builtin Time
    for dependency in ('fes_msgs/FootForce', 'std_msgs/Header', 'builtin_interfaces/Time'):
        assert f'\nMSG: {dependency}\n' in text
    assert 'fes_msgs/msg/Insoles' in get_types_from_msg(text, 'fes_msgs/msg/Insoles')
    assert 'fes_msgs/msg/Insoles' in generate_dynamic('fes_msgs/msg/Insoles', text)
    with pytest.raises(SchemaError):
        ros2msg_schema('fes_msgs/msg/NoSuchType')
    with pytest.raises(SchemaError):
        ros2msg_schema('no_such_package/msg/Type')


def test_qos_yaml_round_trip_and_rosbags_reads_it() -> None:
    text = profiles_to_yaml([QOS])
    assert '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n' in text
    assert '  lifespan:\n    sec: 1\n    nsec: 500000000\n' in text
    assert profiles_from_yaml(text) == [QOS]
    (parsed,) = parse_qos(text)
    assert parsed.reliability.name == 'RELIABLE'
    assert parsed.durability.name == 'TRANSIENT_LOCAL'
    assert parsed.depth == 7
    assert profiles_to_yaml([]) == '' and profiles_from_yaml('') == []


def test_topic_filter() -> None:
    everything = TopicFilter()
    assert everything.accepts('/anything')
    sensors = TopicFilter(include=['/joint_states', '/imu/.*'], exclude=['/imu/foot_.*'])
    assert sensors.accepts('/joint_states') and sensors.accepts('/imu/pelvis')
    assert not sensors.accepts('/imu/foot_left')          # excluded wins
    assert not sensors.accepts('/joint_states_raw')       # whole-name match
    assert not sensors.accepts('/stim/command')
    with pytest.raises(ValueError, match='bad topic pattern'):
        TopicFilter(include=['(unclosed'])


def test_session_files_are_never_overwritten(tmp_path) -> None:
    first = session_path(str(tmp_path / 'bags'), 'trial')
    first.write_bytes(b'x')
    second = session_path(str(tmp_path / 'bags'), 'trial')
    assert (first.name, second.name) == ('trial.mcap', 'trial_2.mcap')
    with pytest.raises(ValueError):
        session_path(str(tmp_path), '../escape')
    assert default_session_name().startswith('session_')


class FakeClock:
    """A monotonic clock the test sets by hand."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def write_messages(path: pathlib.Path, count: int, chunk_size: int = 500) -> BagWriter:
    writer = BagWriter(str(path), chunk_size_bytes=chunk_size, chunk_interval_s=3600.0)
    channel = writer.add_channel('/t', 'std_msgs/msg/String', 'string data\n', [QOS])
    writer.add_metadata('session', {'session_name': 'units'})
    for i in range(count):
        # CDR of std_msgs/String: 4-byte header, 4-byte length, text, NUL; 100 bytes in all.
        text = f'{i:091d}'.encode()
        writer.write(channel, i, b'\x00\x01\x00\x00' + (92).to_bytes(4, 'little') + text + b'\0')
    return writer


def test_chunks_close_at_the_size_bound(tmp_path) -> None:
    writer = write_messages(tmp_path / 'size.mcap', 12)
    # 100-byte messages and a 500-byte bound: chunks of 5, 5, then 2 still open.
    assert (writer.chunks_flushed, writer.pending_messages) == (2, 2)
    writer.close()


def test_chunks_close_at_the_time_bound(tmp_path) -> None:
    clock = FakeClock()
    path = tmp_path / 'time.mcap'
    writer = BagWriter(str(path), chunk_size_bytes=1 << 20, chunk_interval_s=0.5,
                       monotonic=clock)
    channel = writer.add_channel('/t', 'std_msgs/msg/String', 'string data\n', [QOS])
    for i in range(3):
        writer.write(channel, i, b'\x00\x01\x00\x00\x01\x00\x00\x00\x00')
    clock.now = 0.49
    assert not writer.maybe_flush()
    assert bag_recovery.recover(str(path), str(tmp_path / 'r1.mcap')).messages == 0
    clock.now = 0.5
    assert writer.maybe_flush() and writer.pending_messages == 0
    assert bag_recovery.recover(str(path), str(tmp_path / 'r2.mcap')).messages == 3
    assert not writer.maybe_flush()            # nothing open: nothing to write
    writer.close()
    assert bag_reader.is_complete(str(path))


def test_each_topic_has_chunks_of_its_own(tmp_path) -> None:
    path = tmp_path / 'topics.mcap'
    writer = BagWriter(str(path), chunk_size_bytes=300, chunk_interval_s=3600.0)
    channels = [writer.add_channel(t, 'std_msgs/msg/String', 'string data\n', [QOS])
                for t in ('/a', '/b', '/c')]
    for i in range(20):
        writer.write(channels[i % 3], i, b'\x00\x01\x00\x00' + bytes(36))
    writer.close()
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert all(len(c.message_index_offsets) == 1 for c in summary.chunk_indexes)
    assert len(summary.chunk_indexes) > 3
    # A reader asking for one topic gets it, in order, and the file reads in log-time order.
    assert [m.log_time_ns for m in bag_reader.iter_raw(str(path), ['/b'])] == list(
        range(1, 20, 3))
    assert [m.log_time_ns for m in bag_reader.iter_raw(str(path))] == list(range(20))
