"""Unit tests of the recording package: schemas, QoS metadata, filters, chunks, recovery."""

import pathlib
import shutil

from fes_recording import bag_reader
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
    assert bag_reader.recover(str(path), str(tmp_path / 'r1.mcap')).messages == 0
    clock.now = 0.5
    assert writer.maybe_flush() and writer.pending_messages == 0
    assert bag_reader.recover(str(path), str(tmp_path / 'r2.mcap')).messages == 3
    assert not writer.maybe_flush()            # nothing open: nothing to write
    writer.close()
    assert bag_reader.is_complete(str(path))


def test_a_file_cut_anywhere_recovers_every_complete_chunk(tmp_path) -> None:
    path = tmp_path / 'whole.mcap'
    write_messages(path, 23).close()
    with open(path, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    data = path.read_bytes()
    cut_path, out = tmp_path / 'cut.mcap', str(tmp_path / 'recovered.mcap')
    for cut in list(range(0, len(data), 29)) + [len(data) - 1]:
        cut_path.write_bytes(data[:cut])
        # Messages have log time i, so a chunk holds end - start + 1 of them.
        expected = sum(c.message_end_time - c.message_start_time + 1 for c in chunks
                       if c.chunk_start_offset + c.chunk_length <= cut)
        report = bag_reader.recover(str(cut_path), out)
        assert report.messages == expected, f'cut at {cut}'
        assert [m.log_time_ns for m in bag_reader.iter_raw(out)] == list(range(expected))
        assert not report.complete
    shutil.copy(path, cut_path)
    report = bag_reader.recover(str(cut_path), out)
    assert report.complete and report.messages == 23 and report.stop_reason == ''
    assert bag_reader.read_metadata(out)['session'] == {'session_name': 'units'}


def test_a_corrupted_chunk_is_not_recovered(tmp_path) -> None:
    path = tmp_path / 'whole.mcap'
    write_messages(path, 12).close()
    with open(path, 'rb') as stream:
        first, second = make_reader(stream).get_summary().chunk_indexes[:2]
    data = bytearray(path.read_bytes())
    data[second.chunk_start_offset + second.chunk_length - 10] ^= 0xFF   # inside chunk 2
    path.write_bytes(bytes(data))
    report = bag_reader.recover(str(path), str(tmp_path / 'r.mcap'))
    assert report.messages == first.message_end_time - first.message_start_time + 1
    assert report.stop_reason


def test_recover_command_line(tmp_path, capsys) -> None:
    path = tmp_path / 'whole.mcap'
    write_messages(path, 12).close()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(path.read_bytes()[:-100])
    assert bag_reader.main([str(cut), str(tmp_path / 'fixed.mcap')]) == 0
    assert 'cut (' in capsys.readouterr().out
    assert bag_reader.is_complete(str(tmp_path / 'fixed.mcap'))
    assert len(list(bag_reader.iter_raw(str(tmp_path / 'fixed.mcap')))) == 12
