"""
The rosbag2 metadata record, and recordings split into a bag directory as rosbag2 does.

Independent checks: the ``mcap`` library's summary statistics for the counts and times of the
``rosbag2`` record, ``rosbags`` for the QoS list of version 9 and for reading a bag directory
(it reads ``metadata.yaml`` and the files it lists, as ``ros2 bag`` does).
"""

import pathlib
import tracemalloc

from fes_recording import bag_reader, rosbag2_metadata
from fes_recording.bag_writer import BagWriter
from fes_recording.recording import RecordingWriter
from mcap.reader import make_reader
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2.metadata import parse_qos
import yaml

QOS = {'history': 'keep_last', 'depth': 7, 'reliability': 'reliable',
       'durability': 'transient_local', 'deadline_ns': 0, 'lifespan_ns': 1_500_000_000,
       'liveliness': 'automatic', 'liveliness_lease_duration_ns': 0,
       'avoid_ros_namespace_conventions': False}
T0_NS = 1_750_000_000 * 10**9
STEP_NS = 10_000_000                    # 100 Hz


def string_cdr(text: str) -> bytes:
    data = text.encode() + b'\0'
    return b'\x00\x01\x00\x00' + len(data).to_bytes(4, 'little') + data


def test_every_file_has_the_rosbag2_record_ros2_bag_info_reads(tmp_path) -> None:
    path = tmp_path / 'one.mcap'
    writer = BagWriter(str(path), chunk_size_bytes=2000)
    ids = [writer.add_channel(t, 'std_msgs/msg/String', 'string data\n', [QOS], 'RIHS01_ab')
           for t in ('/a', '/b')]
    for i in range(300):
        writer.write(ids[i % 3 == 0], T0_NS + i * STEP_NS, string_cdr(f'{i}'))
    writer.close()
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        stats = reader.get_summary().statistics
        records = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        channels = reader.get_summary().channels
    assert set(records['rosbag2']) == {'serialized_metadata'}          # rosbag2 Jazzy's key
    bag = rosbag2_metadata.parse_record(records['rosbag2'])
    assert bag['version'] == 9 and bag['storage_identifier'] == 'mcap'
    assert bag['message_count'] == stats.message_count == 300
    assert bag['starting_time'] == {'nanoseconds_since_epoch': stats.message_start_time}
    assert bag['duration'] == {'nanoseconds': stats.message_end_time - stats.message_start_time}
    counts = {channels[i].topic: n for i, n in stats.channel_message_counts.items()}
    topics = {t['topic_metadata']['name']: t for t in bag['topics_with_message_count']}
    assert {name: t['message_count'] for name, t in topics.items()} == counts == {
        '/a': 200, '/b': 100}
    meta = topics['/a']['topic_metadata']
    assert (meta['type'], meta['serialization_format'], meta['type_description_hash']) == (
        'std_msgs/msg/String', 'cdr', 'RIHS01_ab')
    (qos,) = parse_qos(meta['offered_qos_profiles'])          # version 9: a list, not a string
    assert (qos.depth, qos.reliability.name, qos.durability.name) == (7, 'RELIABLE',
                                                                      'TRANSIENT_LOCAL')
    assert qos.lifespan.sec == 1 and qos.lifespan.nsec == 500_000_000
    assert bag['relative_file_paths'] == ['one.mcap']
    assert bag['files'] == [{'path': 'one.mcap', 'starting_time': bag['starting_time'],
                             'duration': bag['duration'], 'message_count': 300}]


def record(tmp_path: pathlib.Path, seconds: float, **bounds: object) -> RecordingWriter:
    """Record ``seconds`` of two topics at 100 and 20 Hz with the given split bounds."""
    writer = RecordingWriter(str(tmp_path), 'trial', chunk_size_bytes=2048, **bounds)
    fast = writer.add_channel('/fast', 'std_msgs/msg/String', 'string data\n', [QOS])
    writer.add_metadata('session', {'session_name': 'trial'})
    slow = None
    for i in range(int(seconds * 100)):
        if i == 150:            # a topic that appears late is in every later file
            slow = writer.add_channel('/slow', 'std_msgs/msg/String', 'string data\n', [QOS])
        writer.write(fast, T0_NS + i * STEP_NS, string_cdr(f'fast {i:06d}'))
        if slow is not None and i % 5 == 0:
            writer.write(slow, T0_NS + i * STEP_NS + 1, string_cdr(f'slow {i:06d}'))
    writer.close()
    return writer


def test_split_by_duration_gives_a_bag_directory_ros2_bag_reads(tmp_path) -> None:
    writer = record(tmp_path, 10.0, max_bag_duration_s=3.0)
    bag = tmp_path / 'trial'
    assert writer.path == bag and bag.is_dir()
    names = [f'trial_{i}.mcap' for i in range(4)]
    assert sorted(p.name for p in bag.iterdir()) == sorted(names + ['metadata.yaml'])
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == names
    spans = []
    for name, entry in zip(names, info['files']):
        with open(bag / name, 'rb') as stream:
            stats = make_reader(stream).get_summary().statistics
        # No file spans more than 3 s of log time; each says what it holds.
        assert stats.message_end_time - stats.message_start_time <= 3 * 10**9
        assert entry['message_count'] == stats.message_count
        assert entry['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
        spans.append(stats.message_start_time)
    # A file ends before the first message more than 3 s after its first (rosbag2's rule).
    expected, start = [], None
    for i in range(1000):
        for t in [T0_NS + i * STEP_NS] + ([T0_NS + i * STEP_NS + 1] if i >= 150 and i % 5 == 0
                                          else []):
            if start is None or t - start > 3 * 10**9:
                start = t
                expected.append(t)
    assert spans == expected
    # rosbags reads the directory (metadata.yaml and every file): all messages, in order.
    with AnyReader([bag]) as reader:
        read = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert len(read) == info['message_count'] == 1000 + 170
    assert [t for _, t, _ in read] == sorted(t for _, t, _ in read)
    assert read == [(m.topic, m.log_time_ns, m.data) for m in bag_reader.iter_raw(str(bag))]
    # Every file stands alone: its topics, the metadata, per-topic sequences go on.
    for name in names[1:]:
        assert set(bag_reader.read_channels(str(bag / name))) == {'/fast', '/slow'}
        assert bag_reader.read_metadata(str(bag / name))['session'] == {'session_name': 'trial'}
    sequences = [m.sequence for m in bag_reader.iter_raw(str(bag), ['/fast'])]
    assert sequences == list(range(1, 1001))
    # The last file's rosbag2 record describes the whole bag, as metadata.yaml does.
    last = rosbag2_metadata.parse_record(bag_reader.read_metadata(str(bag / names[-1]))['rosbag2'])
    assert last == info


def test_split_by_size(tmp_path) -> None:
    writer = record(tmp_path, 10.0, max_bag_size=8 * 1024)
    sizes = [pathlib.Path(f).stat().st_size for f in writer.files]
    assert len(sizes) > 3
    with AnyReader([writer.path]) as reader:
        assert sum(1 for _ in reader.messages()) == 1170
    # A file is closed once it holds the bound: at most one flush of chunks beyond it, plus
    # its summary.
    for file in writer.files[:-1]:
        with open(file, 'rb') as stream:
            summary = make_reader(stream).get_summary()
        data_end = max(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)
        assert 8 * 1024 <= data_end < 8 * 1024 + 2 * 2048 + 1024


def test_bad_bounds_are_refused(tmp_path) -> None:
    with pytest.raises(ValueError, match='at least 1024'):
        RecordingWriter(str(tmp_path), 'x', max_bag_size=100)
    with pytest.raises(ValueError, match='negative'):
        RecordingWriter(str(tmp_path), 'x', max_bag_duration_s=-1.0)
    assert not list(tmp_path.iterdir())


def test_splitting_bounds_the_writer_memory(tmp_path) -> None:
    def growth(**bounds: object) -> int:
        """Bytes the writer holds more after the second half of a long recording."""
        writer = RecordingWriter(str(tmp_path), 'memory', chunk_size_bytes=256, **bounds)
        channel = writer.add_channel('/t', 'std_msgs/msg/String', 'string data\n', [QOS])
        held = []
        tracemalloc.start()
        for half in range(2):
            for i in range(1500):
                writer.write(channel, T0_NS + (half * 1500 + i) * STEP_NS, string_cdr('x' * 40))
            held.append(tracemalloc.get_traced_memory()[0])
        tracemalloc.stop()
        writer.close()
        return held[1] - held[0]
    unsplit = growth()
    split = growth(max_bag_duration_s=5.0)
    # Without split the chunk indexes of the second half are still held (about 80 B each).
    assert unsplit > 15_000
    assert split < unsplit / 4
