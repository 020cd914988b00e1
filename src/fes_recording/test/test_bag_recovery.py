"""
Recovery of cut and damaged recordings, and the account of what was lost.

The truth each test compares against comes from the intact file, read by the ``mcap`` library
(its messages, and its chunk indexes for where each chunk lies and which messages it holds):
after damage to some bytes, exactly the messages of the chunks those bytes touch are lost, the
account names them per topic with their time span, every other message is recovered unchanged,
and the command exits 1 (0 when nothing is lost, 2 when the file is no MCAP at all).
"""

import pathlib
from typing import Dict, List, Set, Tuple

from fes_recording import bag_reader, bag_recovery
from fes_recording.bag_writer import BagWriter
from fes_recording.replay import cli as replay
from mcap.reader import make_reader
import pytest

QOS = {'history': 'keep_last', 'depth': 7, 'reliability': 'reliable',
       'durability': 'volatile', 'deadline_ns': 0, 'lifespan_ns': 0,
       'liveliness': 'automatic', 'liveliness_lease_duration_ns': 0,
       'avoid_ros_namespace_conventions': False}
TOPICS = ('/fast', '/medium', '/slow')
T0_NS = 1_700_000_000_000_000_000


def string_cdr(text: str) -> bytes:
    """Return std_msgs/String as CDR (encapsulation, length with NUL, text)."""
    data = text.encode() + b'\0'
    return b'\x00\x01\x00\x00' + len(data).to_bytes(4, 'little') + data


def write_session(path: pathlib.Path, count: int = 600) -> None:
    """Three topics at different rates, every log time distinct, chunks of about 1 KiB."""
    writer = BagWriter(str(path), chunk_size_bytes=1024, chunk_interval_s=3600.0)
    ids = [writer.add_channel(t, 'std_msgs/msg/String', 'string data\n', [QOS]) for t in TOPICS]
    writer.add_metadata('session', {'session_name': 'damaged'})
    for i in range(count):
        for channel, every in zip(ids, (1, 3, 7)):
            if i % every == 0:
                writer.write(channel, T0_NS + i * 10_000_000 + channel, string_cdr(f'{i:040d}'))
    writer.close()


def messages(path: pathlib.Path) -> List[Tuple[str, int, bytes]]:
    """Return (topic, log time, data) of every message, read by the mcap library."""
    with open(path, 'rb') as stream:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(stream).iter_messages()]


def chunks(path: pathlib.Path) -> List[Tuple[int, int, str, int, int]]:
    """Return (start, end, topic, first, last log time) of each chunk, from the mcap library."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    found = []
    for index in summary.chunk_indexes:
        (channel_id,) = index.message_index_offsets
        found.append((index.chunk_start_offset, index.chunk_start_offset + index.chunk_length,
                      summary.channels[channel_id].topic, index.message_start_time,
                      index.message_end_time))
    return found


def lost_in(path: pathlib.Path, start: int, end: int) -> Set[Tuple[str, int]]:
    """Return the (topic, log time) of the messages in chunks that bytes start..end touch."""
    hit = [(topic, first, last) for c_start, c_end, topic, first, last in chunks(path)
           if c_start < end and start < c_end]
    return {(topic, t) for topic, t, _ in messages(path)
            if any(topic == h and first <= t <= last for h, first, last in hit)}


def damaged_copy(source: pathlib.Path, target: pathlib.Path, at: int, size: int) -> None:
    data = bytearray(source.read_bytes())
    for i in range(at, at + size):
        data[i] ^= 0xA5
    target.write_bytes(bytes(data))


def first_message_index(path: pathlib.Path, topic: str) -> int:
    """Return the byte offset of the message index of ``topic``'s first chunk."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    index = next(c for c in summary.chunk_indexes
                 if summary.channels[next(iter(c.message_index_offsets))].topic == topic)
    (at,) = index.message_index_offsets.values()
    return at


@pytest.fixture
def session(tmp_path) -> pathlib.Path:
    path = tmp_path / 'whole.mcap'
    write_session(path)
    return path


def test_sixty_four_damaged_bytes_lose_only_their_chunks_and_say_which(
        session, tmp_path, capsys) -> None:
    original = messages(session)
    layout = chunks(session)
    # 64 bytes inside one chunk's compressed data; across the end of one chunk into the next
    # record (a message index); across two chunks of different topics.
    middle = layout[len(layout) // 2]
    for at in (middle[0] + 100, middle[1] - 32, layout[10][1] - 40):
        damaged, fixed = tmp_path / f'damaged_{at}.mcap', tmp_path / f'fixed_{at}.mcap'
        damaged_copy(session, damaged, at, 64)
        lost = lost_in(session, at, at + 64)
        assert lost, 'the damage must touch a chunk'
        assert bag_reader.main([str(damaged), str(fixed)]) == 1
        out = capsys.readouterr().out
        kept = messages(fixed)
        assert kept == [m for m in original if (m[0], m[1]) not in lost]
        report = bag_recovery.scan(str(damaged))
        assert report.lost_messages == len(lost) and not report.uncounted
        for topic in TOPICS:
            times = sorted(t for name, t in lost if name == topic)
            account = report.topics[topic]
            assert account.lost == len(times)
            assert account.recovered == sum(1 for m in kept if m[0] == topic)
            if times:
                assert account.lost_spans == [(times[0], times[-1])], topic
                assert f'{(times[0] - T0_NS) * 1e-9:.3f}-{(times[-1] - T0_NS) * 1e-9:.3f}' in out
        assert f'{len(lost)} messages lost' in out.splitlines()[0]
        assert bag_reader.read_metadata(str(fixed))['session'] == {'session_name': 'damaged'}


def test_a_damaged_record_length_is_skipped_to_the_next_valid_record(session, tmp_path) -> None:
    original = messages(session)
    start, end, topic, first, last = chunks(session)[5]
    damaged, fixed = tmp_path / 'damaged.mcap', tmp_path / 'fixed.mcap'
    data = bytearray(session.read_bytes())
    data[start + 1:start + 9] = (10**12).to_bytes(8, 'little')     # a length past the end
    damaged.write_bytes(bytes(data))
    report = bag_recovery.recover(str(damaged), str(fixed))
    lost = {(topic, t) for name, t, _ in original if name == topic and first <= t <= last}
    assert messages(fixed) == [m for m in original if (m[0], m[1]) not in lost]
    assert report.lost_messages == len(lost) == report.topics[topic].lost
    assert report.damage[0].start == start


def test_a_file_cut_anywhere_recovers_every_complete_chunk(session, tmp_path) -> None:
    original = messages(session)
    layout = chunks(session)
    data = session.read_bytes()
    cut_path, out = tmp_path / 'cut.mcap', tmp_path / 'recovered.mcap'
    # Cuts at, just after and inside the first chunks, in the summary, before the last byte.
    cuts = [0, 5, 8, 20] + [at for start, end, *_ in layout[:5]
                            for at in (start, start + 1, (start + end) // 2, end - 1, end)]
    cuts += [layout[-1][1] + 30, len(data) - 100, len(data) - 1]
    for cut in cuts:
        cut_path.write_bytes(data[:cut])
        whole = {(topic, first) for _, end, topic, first, _ in layout if end <= cut}
        first_of = {(topic, first): last for _, _, topic, first, last in layout}
        expected = [m for m in original if any(
            m[0] == topic and first <= m[1] <= first_of[(topic, first)]
            for topic, first in whole if topic == m[0])]
        report = bag_recovery.recover(str(cut_path), str(out))
        assert messages(out) == expected, f'cut at {cut}'
        assert not report.complete
        assert report.messages == len(expected)


def test_command_line_exit_codes_and_check_only(session, tmp_path, capsys) -> None:
    assert bag_reader.main([str(session)]) == 0                   # intact, check only
    assert capsys.readouterr().out.startswith(f'{session}: intact: 886 messages on 3 topics')
    cut = tmp_path / 'cut.mcap'
    start, end = chunks(session)[30][:2]
    cut.write_bytes(session.read_bytes()[:(start + end) // 2])     # inside a chunk
    assert bag_reader.main([str(cut), str(tmp_path / 'fixed.mcap')]) == 1
    out = capsys.readouterr().out
    assert 'DAMAGED: the file ends inside' in out and 'uncounted' in out
    assert bag_reader.is_complete(str(tmp_path / 'fixed.mcap'))
    boundary = tmp_path / 'boundary.mcap'             # cut between two records: none lost
    boundary.write_bytes(session.read_bytes()[:chunks(session)[4][0]])
    assert bag_reader.main([str(boundary)]) == 0
    assert 'not finished' in capsys.readouterr().out
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'not a recording at all' * 10)
    assert bag_reader.main([str(garbage)]) == 2
    assert 'not an MCAP' in capsys.readouterr().err
    assert bag_reader.main([str(tmp_path / 'missing.mcap')]) == 2
    assert bag_reader.main([str(session), str(session)]) == 2      # never overwrite the source


def test_reading_a_cut_or_damaged_file_names_the_problem_and_the_command(
        session, tmp_path) -> None:
    cut = tmp_path / 'cut.mcap'
    start, end = chunks(session)[30][:2]
    cut.write_bytes(session.read_bytes()[:(start + end) // 2])
    with pytest.raises(bag_reader.BagError) as error:
        bag_reader.read_channels(str(cut))
    assert 'not finished' in str(error.value) and 'the file ends inside' in str(error.value)
    assert f'python -m fes_recording.bag_reader {cut} ' in str(error.value)
    damaged = tmp_path / 'damaged.mcap'
    start, end = chunks(session)[7][:2]
    damaged_copy(session, damaged, (start + end) // 2 - 8, 16)     # inside the chunk
    with pytest.raises(bag_reader.BagError) as error:
        list(bag_reader.iter_raw(str(damaged)))
    assert f'the chunk at byte {start} is damaged' in str(error.value)
    assert 'messages lost' in str(error.value)
    assert 'python -m fes_recording.bag_reader' in str(error.value)


def test_replay_of_a_cut_file_says_so_without_a_traceback(session, tmp_path, capsys) -> None:
    cut = tmp_path / 'cut.mcap'
    start, end = chunks(session)[30][:2]
    cut.write_bytes(session.read_bytes()[:(start + end) // 2])
    assert replay.main([str(cut)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('replay: ') and 'Traceback' not in err
    assert 'python -m fes_recording.bag_reader' in err


def recovered_counts(report: bag_recovery.RecoveryReport) -> Dict[str, int]:
    return {topic: account.recovered for topic, account in report.topics.items()}


def test_an_intact_file_recovers_whole(session, tmp_path) -> None:
    report = bag_recovery.recover(str(session), str(tmp_path / 'copy.mcap'))
    assert report.complete and not report.lost_anything and report.stop_reason == ''
    assert recovered_counts(report) == {'/fast': 600, '/medium': 200, '/slow': 86}
    assert messages(tmp_path / 'copy.mcap') == messages(session)


def test_a_damaged_message_index_is_caught_and_rebuilt(session, tmp_path, capsys) -> None:
    """Message indexes have no CRC: a reader must not follow a damaged one to wrong bytes."""
    at = first_message_index(session, '/fast')
    damaged, fixed = tmp_path / 'damaged.mcap', tmp_path / 'fixed.mcap'
    damaged_copy(session, damaged, at + 9 + 6 + 16 + 8, 2)   # the second entry's offset
    with pytest.raises(bag_reader.BagError, match='does not match the chunk'):
        list(bag_reader.iter_raw(str(damaged), ['/fast']))
    with bag_reader.Recording(str(damaged)) as recording, \
            pytest.raises(bag_reader.BagError, match='does not match the chunk'):
        recording.topic_blocks(['/fast'])
    assert bag_reader.main([str(damaged), str(fixed)]) == 0      # nothing was lost
    assert 'intact but for its indexes' in capsys.readouterr().out
    assert messages(fixed) == messages(session)


def test_damage_that_held_only_message_indexes_loses_nothing(session, tmp_path, capsys) -> None:
    """A damaged index record's header (its opcode and length): the same verdict as its body."""
    at = first_message_index(session, '/medium')
    damaged, fixed = tmp_path / 'damaged.mcap', tmp_path / 'fixed.mcap'
    damaged_copy(session, damaged, at, 9)
    report = bag_recovery.recover(str(damaged), str(fixed))
    assert not report.lost_anything and report.lost_messages == 0, report.damage
    assert all(not account.lost_spans for account in report.topics.values()), report.topics
    assert report.repaired and 'only message indexes' in report.repaired[-1]
    assert bag_reader.main([str(damaged), str(tmp_path / 'again.mcap')]) == 0
    assert 'intact but for its indexes' in capsys.readouterr().out
    assert messages(fixed) == messages(session)
