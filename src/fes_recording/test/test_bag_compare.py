"""bag_compare: two recordings are the same message by message, from a stamp on, or not."""

import pathlib
import struct

from fes_recording import bag_compare
from fes_recording.bag_writer import BagWriter

QOS = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
       'durability': 'volatile', 'deadline_ns': 9223372036854775807,
       'lifespan_ns': 9223372036854775807, 'liveliness': 'automatic',
       'liveliness_lease_duration_ns': 0, 'avoid_ros_namespace_conventions': False}
SEPARATOR = '=' * 80
HEADER_SCHEMA = ('std_msgs/Header header\nfloat64 value\n'
                 f'{SEPARATOR}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\n'
                 f'string frame_id\n{SEPARATOR}\nMSG: builtin_interfaces/Time\nint32 sec\n'
                 'uint32 nanosec\n')


def stamped(sec: int, nanosec: int, value: float, padding: bytes = b'\0' * 3) -> bytes:
    """CDR of a message that is a Header (empty frame_id) and a float64."""
    return (b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nanosec) + struct.pack('<I', 1) +
            b'\0' + padding + struct.pack('<d', value))


def write(path: pathlib.Path, values: list, log_offset_ns: int = 0, first_ms: int = 0,
          also: dict = None, padding: bytes = b'\0' * 3) -> str:
    """Write ``values`` on /stim/command, 10 ms apart, and ``also`` {topic: values} likewise."""
    writer = BagWriter(str(path), chunk_size_bytes=1 << 16, chunk_interval_s=3600.0)
    for topic, topic_values in {'/stim/command': values, **(also or {})}.items():
        channel = writer.add_channel(topic, 'test_msgs/msg/Stamped', HEADER_SCHEMA, [QOS])
        for index, value in enumerate(topic_values):
            ms = first_ms + 10 * index
            writer.write(channel, log_offset_ns + ms * 1_000_000,
                         stamped(ms // 1000, (ms % 1000) * 1_000_000, value, padding))
    writer.close()
    return str(path)


def test_the_same_messages_are_identical_whatever_the_log_times(tmp_path) -> None:
    values = [0.0, 1.0, 2.0, 3.0]
    a = write(tmp_path / 'a.mcap', values)
    b = write(tmp_path / 'b.mcap', values, log_offset_ns=10**18)
    [result] = bag_compare.compare(a, b, ['/stim/command'])
    assert result.identical and result.count_a == 4
    assert bag_compare.main([a, b, '--topics', '/stim/command']) == 0


def test_a_changed_value_is_found_at_its_message(tmp_path) -> None:
    a = write(tmp_path / 'a.mcap', [0.0, 1.0, 2.0, 3.0])
    b = write(tmp_path / 'b.mcap', [0.0, 1.0, 2.5, 3.0])
    [result] = bag_compare.compare(a, b, ['/stim/command'])
    assert not result.identical
    assert result.first_difference == 2 and abs(result.stamp_a_s - 0.02) < 1e-9
    assert bag_compare.main([a, b, '--topics', '/stim/command']) == 1


def test_from_a_stamp_on_and_up_to_the_earlier_end(tmp_path) -> None:
    # b began recording 20 ms later and ran 10 ms longer: from 0.02 s on, up to a's end, equal.
    a = write(tmp_path / 'a.mcap', [0.0, 1.0, 2.0, 3.0])
    b = write(tmp_path / 'b.mcap', [2.0, 3.0, 4.0], first_ms=20)
    [result] = bag_compare.compare(a, b, ['/stim/command'], from_s=0.02)
    assert result.identical and result.count_a == result.count_b == 2
    [whole] = bag_compare.compare(a, b, ['/stim/command'])
    assert not whole.identical


def test_an_unreadable_file_is_exit_status_2(tmp_path) -> None:
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'not an mcap')
    good = write(tmp_path / 'a.mcap', [0.0])
    assert bag_compare.main([str(bad), good]) == 2


def test_each_topic_is_compared_up_to_its_earlier_end(tmp_path) -> None:
    # The recorder stopped between two topics' last messages in b: the missing last truth
    # message is no difference, a changed one before it is.
    truth = '/plant/truth/joint_states'
    a = write(tmp_path / 'a.mcap', [0.0, 1.0, 2.0], also={truth: [5.0, 6.0, 7.0]})
    b = write(tmp_path / 'b.mcap', [0.0, 1.0, 2.0], also={truth: [5.0, 6.0]})
    results = bag_compare.compare(a, b, ['/stim/command', truth])
    assert all(r.identical for r in results), results
    assert [r.count_a for r in results] == [3, 2]
    c = write(tmp_path / 'c.mcap', [0.0, 1.0, 2.0], also={truth: [5.0, 6.5]})
    assert not bag_compare.compare(a, c, ['/stim/command', truth])[1].identical


def test_alignment_padding_is_not_content(tmp_path) -> None:
    # The middleware leaves the padding before an aligned field uninitialised: equal messages
    # may differ there, and are still the same; a sign of zero is content.
    a = write(tmp_path / 'a.mcap', [0.0, 1.0])
    b = write(tmp_path / 'b.mcap', [0.0, 1.0], padding=b'\x05\x00\x7f')
    [result] = bag_compare.compare(a, b, ['/stim/command'])
    assert result.identical and result.count_a == 2
    c = write(tmp_path / 'c.mcap', [-0.0, 1.0], padding=b'\x05\x00\x7f')
    [signed] = bag_compare.compare(a, c, ['/stim/command'])
    assert signed.first_difference == 0
