"""
Recovery of cut or damaged MCAP recordings, with an exact account of what was lost.

``scan()`` reads a file record by record. A chunk whose bytes are damaged (it fails to
decompress, or its CRC) is skipped by its length; bytes that are no record at all (a damaged
length or opcode) are skipped to the next offset where a whole, valid record starts; a file cut
by a crash ends inside its last record. What each skipped region held is known from what
survives: the message indexes written after every chunk (per topic: how many messages, at which
log times), the chunk header (its time span), and, when the file was finished, its summary
(every topic's message count). ``recover()`` writes every intact record to a new, indexed MCAP.

``python -m fes_recording.bag_reader SRC [DST]`` prints the account (per topic: recovered,
lost, the lost time ranges) and exits 0 if nothing was lost, 1 if something was, 2 if SRC is not
a readable MCAP at all.
"""

import argparse
import dataclasses
import datetime
import mmap
import os
import re
import struct
import sys
from typing import Dict, Iterator, List, Optional, Tuple
import zlib

from fes_recording import mcap_format as fmt
from fes_recording import rosbag2_metadata
from fes_recording.bag_writer import BagWriter
from fes_recording.qos_metadata import profiles_from_yaml
import lz4.frame
import zstandard

# A record worth trying after damaged bytes: an opcode that may stand between chunks, then a
# length below 4 GiB (its four high bytes zero).
_RESYNC = re.compile(rb'[\x03\x04\x06\x07\x0c\x0f][\x00-\xff]{4}\x00\x00\x00\x00', re.DOTALL)
_MAX_UNCOMPRESSED = 1 << 32


@dataclasses.dataclass
class Damage:
    """A region of the file that could not be used."""

    start: int                      # byte offsets, end exclusive
    end: int
    what: str
    start_ns: Optional[int] = None  # the time span of the messages it held, when known
    end_ns: Optional[int] = None
    # channel id -> log times of the messages it held (from the message indexes after it)
    lost: Dict[int, List[int]] = dataclasses.field(default_factory=dict)
    counted: bool = False           # the message indexes of this region were read


@dataclasses.dataclass
class TopicAccount:
    """One topic's messages: recovered, known to be lost, and when."""

    recovered: int = 0
    first_ns: Optional[int] = None
    last_ns: Optional[int] = None
    lost: int = 0
    lost_spans: List[Tuple[int, int]] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class RecoveryReport:
    """What ``scan()`` or ``recover()`` found in a recording."""

    source: str
    complete: bool                  # the file had its footer and a valid summary
    messages: int = 0               # recovered
    channels: int = 0
    metadata: int = 0
    topics: Dict[str, TopicAccount] = dataclasses.field(default_factory=dict)
    damage: List[Damage] = dataclasses.field(default_factory=list)
    unfinished: bool = False        # no footer: the writer did not finish
    # damage that lost nothing: indexes that did not match their chunk (the copy rebuilds them)
    repaired: List[str] = dataclasses.field(default_factory=list)

    @property
    def lost_messages(self) -> int:
        """Messages known to be lost (the ``uncounted`` regions may hold more)."""
        return sum(a.lost for a in self.topics.values())

    @property
    def uncounted(self) -> List[Damage]:
        """Damaged regions whose messages could not be counted (no index, no summary)."""
        return [d for d in self.damage if not d.counted]

    @property
    def lost_anything(self) -> bool:
        """Return whether any byte of the file could not be used."""
        return bool(self.damage) or self.lost_messages > 0

    @property
    def stop_reason(self) -> str:
        """Return the first problem found ('' if none)."""
        return self.damage[0].what if self.damage else ''


class _Summary:
    """The summary of a finished file, read before the data section (None parts if absent)."""

    def __init__(self, data: bytes) -> None:
        self.valid = False
        self.data_end = len(data)
        self.schemas: Dict[int, fmt.SchemaRecord] = {}
        self.channels: Dict[int, fmt.ChannelRecord] = {}
        self.statistics: Optional[fmt.StatisticsRecord] = None
        self.chunk_indexes: List[fmt.ChunkIndexRecord] = []
        self.metadata_offsets: List[int] = []
        size = len(data)
        footer_at = size - len(fmt.MAGIC) - fmt.FOOTER_SIZE
        if footer_at < len(fmt.MAGIC) or data[size - len(fmt.MAGIC):] != fmt.MAGIC:
            return
        opcode, length = fmt.RECORD_PREFIX.unpack_from(data, footer_at)
        summary_start, _, crc = fmt.FOOTER_CONTENT.unpack_from(data, footer_at + 9)
        if opcode != fmt.OP_FOOTER or length != fmt.FOOTER_CONTENT.size or not (
                len(fmt.MAGIC) <= summary_start <= footer_at):
            return
        if crc and zlib.crc32(data[summary_start:footer_at + 9 + 16]) != crc:
            return
        try:
            position = summary_start
            while position < footer_at:
                opcode, length = fmt.RECORD_PREFIX.unpack_from(data, position)
                cursor = fmt.Cursor(data, position + 9, position + 9 + length)
                if opcode == fmt.OP_SCHEMA:
                    schema = fmt.read_schema(cursor)
                    self.schemas[schema.schema_id] = schema
                elif opcode == fmt.OP_CHANNEL:
                    channel = fmt.read_channel(cursor)
                    self.channels[channel.channel_id] = channel
                elif opcode == fmt.OP_STATISTICS:
                    self.statistics = fmt.read_statistics(cursor)
                elif opcode == fmt.OP_CHUNK_INDEX:
                    self.chunk_indexes.append(fmt.read_chunk_index(cursor))
                elif opcode == fmt.OP_METADATA_INDEX:
                    self.metadata_offsets.append(fmt.read_metadata_index(cursor)[0])
                position += 9 + length
        except (fmt.FormatError, IndexError):
            return
        self.valid = True
        self.data_end = summary_start


@dataclasses.dataclass
class _Message:
    channel_id: int
    log_time: int
    publish_time: int
    sequence: int
    data: bytes
    offset: int = -1                # in its chunk's records


def _decompress(data: bytes, header: fmt.ChunkHeader) -> bytes:
    """Return a chunk's records, or raise ValueError saying why they are not usable."""
    compressed = data[header.records_start:header.records_start + header.records_length]
    try:
        if header.compression == 'zstd':
            records = zstandard.ZstdDecompressor().decompress(
                compressed, max_output_size=header.uncompressed_size)
        elif header.compression == 'lz4':
            records = lz4.frame.decompress(compressed)
        elif header.compression == '':
            records = bytes(compressed)
        else:
            raise ValueError(f"unknown compression '{header.compression}'")
    except (zstandard.ZstdError, RuntimeError) as error:
        raise ValueError(f'{header.compression} cannot decompress it: {error}') from None
    if len(records) != header.uncompressed_size:
        raise ValueError(f'it decompresses to {len(records)} bytes, not '
                         f'{header.uncompressed_size}')
    if header.uncompressed_crc and zlib.crc32(records) != header.uncompressed_crc:
        raise ValueError('it fails its CRC')
    return records


def _chunk_records(records: bytes) -> List[tuple]:
    """Return the schemas, channels and messages in a chunk's records, in order."""
    found: List[tuple] = []
    position = 0
    while position < len(records):
        if position + 9 > len(records):
            raise ValueError('its last record is cut')
        opcode, length = fmt.RECORD_PREFIX.unpack_from(records, position)
        end = position + 9 + length
        if end > len(records):
            raise ValueError('a record runs past its end')
        cursor = fmt.Cursor(records, position + 9, end)
        if opcode == fmt.OP_MESSAGE:
            _, _, channel_id, sequence, log_time, publish_time = \
                fmt.MESSAGE_PREFIX.unpack_from(records, position)
            found.append(('message', _Message(channel_id, log_time, publish_time, sequence,
                                              records[position + fmt.MESSAGE_PREFIX.size:end],
                                              position)))
        elif opcode == fmt.OP_SCHEMA:
            found.append(('schema', fmt.read_schema(cursor)))
        elif opcode == fmt.OP_CHANNEL:
            found.append(('channel', fmt.read_channel(cursor)))
        position = end
    return found


def _read_record(data: bytes, position: int, end: int) -> Tuple[int, int]:
    """Return (opcode, end of the record) if a whole record starts at ``position``."""
    opcode, length = fmt.RECORD_PREFIX.unpack_from(data, position)
    record_end = position + 9 + length
    if opcode not in fmt.OPCODES or record_end > end:
        raise ValueError('no record')
    return opcode, record_end


def _valid_at(data: bytes, position: int, end: int) -> bool:
    """Return whether a whole, valid record starts at ``position`` (a resync point)."""
    try:
        opcode, record_end = _read_record(data, position, end)
        cursor = fmt.Cursor(data, position + 9, record_end)
        if opcode == fmt.OP_CHUNK:
            header = fmt.read_chunk_header(cursor)
            if header.compression not in ('', 'zstd', 'lz4') or \
                    header.uncompressed_size > _MAX_UNCOMPRESSED:
                return False
            _chunk_records(_decompress(data, header))
        elif opcode == fmt.OP_METADATA:
            fmt.read_metadata(cursor)
        elif opcode == fmt.OP_SCHEMA:
            fmt.read_schema(cursor)
        elif opcode == fmt.OP_CHANNEL:
            fmt.read_channel(cursor)
        elif opcode == fmt.OP_MESSAGE_INDEX:
            fmt.read_message_index(cursor)
        elif opcode != fmt.OP_DATA_END or record_end - position != 13:
            return False
        return cursor.position == record_end or opcode == fmt.OP_DATA_END
    except (ValueError, IndexError, fmt.FormatError):
        return False


def _resync(data: bytes, start: int, end: int) -> Optional[int]:
    """Return the first offset at or after ``start`` where a valid record starts."""
    for match in _RESYNC.finditer(data, start, end):
        if _valid_at(data, match.start(), end):
            return match.start()
    return None


def _walk(data: bytes, summary: _Summary, report: RecoveryReport) -> Iterator[tuple]:
    """Yield ('schema'|'channel'|'message'|'metadata', record) of the usable records."""
    end = summary.data_end
    position = len(fmt.MAGIC)
    if data[:len(fmt.MAGIC)] != fmt.MAGIC:
        report.damage.append(Damage(0, min(len(fmt.MAGIC), len(data)), 'no MCAP magic'))
    previous_chunk: Optional[Damage] = None
    indexed: Dict[int, List[Tuple[int, int]]] = {}   # the last good chunk's messages
    while position < end:
        if position + 9 > end:
            report.damage.append(Damage(position, end, 'the file ends inside a record'))
            return
        try:
            opcode, record_end = _read_record(data, position, end)
        except ValueError:
            opcode, length = fmt.RECORD_PREFIX.unpack_from(data, position)
            resumed = _resync(data, position + 1, end)
            if resumed is None:
                cut = opcode in fmt.OPCODES and position + 9 + length > len(data)
                report.damage.append(_region(data, position, end, cut))
                return
            report.damage.append(Damage(position, resumed, 'bytes that are no MCAP record'))
            previous_chunk = report.damage[-1]
            position = resumed
            continue
        cursor = fmt.Cursor(data, position + 9, record_end)
        try:
            if opcode == fmt.OP_CHUNK:
                previous_chunk = Damage(position, record_end, 'a damaged chunk')
                header = fmt.read_chunk_header(cursor)
                previous_chunk.start_ns = header.message_start_time
                previous_chunk.end_ns = header.message_end_time
                items = _chunk_records(_decompress(data, header))
                previous_chunk = None
                indexed = {}
                for kind, item in items:
                    if kind == 'message':
                        indexed.setdefault(item.channel_id, []).append(
                            (item.log_time, item.offset))
                yield from items
            elif opcode == fmt.OP_MESSAGE_INDEX:
                channel_id, entries = fmt.read_message_index(cursor)
                if previous_chunk is not None:
                    previous_chunk.lost.setdefault(channel_id, []).extend(t for t, _ in entries)
                    previous_chunk.counted = True
                elif sorted(entries) != sorted(indexed.get(channel_id, [])):
                    report.repaired.append(f'the message index at byte {position} does not '
                                           'match its chunk')
            elif opcode == fmt.OP_SCHEMA:
                yield 'schema', fmt.read_schema(cursor)
            elif opcode == fmt.OP_CHANNEL:
                yield 'channel', fmt.read_channel(cursor)
            elif opcode == fmt.OP_METADATA:
                yield 'metadata', fmt.read_metadata(cursor)
            elif opcode == fmt.OP_MESSAGE:
                _, _, channel_id, sequence, log_time, publish_time = \
                    fmt.MESSAGE_PREFIX.unpack_from(data, position)
                yield 'message', _Message(channel_id, log_time, publish_time, sequence,
                                          bytes(data[position + fmt.MESSAGE_PREFIX.size:
                                                     record_end]))
            elif opcode in (fmt.OP_DATA_END, fmt.OP_FOOTER):
                return
        except (ValueError, fmt.FormatError) as error:
            if opcode == fmt.OP_MESSAGE_INDEX and previous_chunk is None:
                report.repaired.append(f'the message index at byte {position} is damaged')
                position = record_end
                continue
            damage = previous_chunk if opcode == fmt.OP_CHUNK else Damage(
                position, record_end, 'a damaged record')
            damage.what = f'{damage.what} ({error})'
            report.damage.append(damage)
        position = record_end


def _region(data: bytes, position: int, end: int, cut: bool) -> Damage:
    """Return the damage of a file's tail: a record cut by the file's end, or garbage."""
    if not cut:
        return Damage(position, end, 'bytes that are no MCAP record, to the end of the file')
    damage = Damage(position, end, 'the file ends inside a record (cut)')
    if data[position] == fmt.OP_CHUNK:
        try:
            start, stop, _, _ = fmt.CHUNK_TIMES.unpack_from(data, position + 9)
            damage.what = 'the file ends inside a chunk (cut)'
            damage.start_ns, damage.end_ns = start, stop
        except struct.error:
            pass
    return damage


def scan(path: str, destination: Optional[str] = None) -> RecoveryReport:
    """Read ``path`` past any damage; write its intact records to ``destination`` if given."""
    with open(path, 'rb') as stream:
        size = os.fstat(stream.fileno()).st_size
        data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) if size else b''
    try:
        return _scan(path, data, destination)
    finally:
        if size:
            data.close()


def _scan(path: str, data: bytes, destination: Optional[str]) -> RecoveryReport:
    summary = _Summary(data)
    report = RecoveryReport(path, complete=summary.valid,
                            unfinished=data[len(data) - len(fmt.MAGIC):] != fmt.MAGIC)
    schemas: Dict[int, fmt.SchemaRecord] = dict(summary.schemas)
    channels: Dict[int, fmt.ChannelRecord] = dict(summary.channels)
    counts: Dict[int, List[Optional[int]]] = {}        # channel -> [count, first, last]
    orphans: Dict[int, int] = {}
    writer = BagWriter(destination) if destination else None
    written: Dict[int, int] = {}
    try:
        for kind, item in _walk(data, summary, report):
            if kind == 'schema':
                schemas.setdefault(item.schema_id, item)
            elif kind == 'channel':
                channels.setdefault(item.channel_id, item)
            elif kind == 'metadata':
                name, entries = item
                if name != rosbag2_metadata.RECORD_NAME:   # stale: the writer writes its own
                    report.metadata += 1
                    if writer:
                        writer.add_metadata(name, entries)
            elif item.channel_id not in channels:
                orphans[item.channel_id] = orphans.get(item.channel_id, 0) + 1
            else:
                entry = counts.setdefault(item.channel_id, [0, item.log_time, item.log_time])
                entry[0] += 1
                entry[1] = min(entry[1], item.log_time)
                entry[2] = max(entry[2], item.log_time)
                if writer:
                    if item.channel_id not in written:
                        written[item.channel_id] = _register(writer, channels[item.channel_id],
                                                             schemas)
                    writer.write(written[item.channel_id], item.log_time, item.data,
                                 item.publish_time, item.sequence)
    finally:
        if writer:
            for channel_id, channel in channels.items():
                if channel_id not in written:
                    written[channel_id] = _register(writer, channel, schemas)
            writer.close()
    _account(report, summary, channels, counts, orphans)
    _set_aside_index_damage(report, summary)
    return report


def _set_aside_index_damage(report: RecoveryReport, summary: _Summary) -> None:
    """
    Move damage that held no data to ``repaired``: what lies between records the file indexes.

    Only a finished file can show it: its summary lists where every chunk and metadata record
    starts (schemas and channels are repeated there), so a damaged region that holds none of
    them held only message indexes, which the copy rebuilds.
    """
    if not summary.valid or report.lost_messages:
        return
    starts = [index.chunk_start_offset for index in summary.chunk_indexes] + \
        summary.metadata_offsets
    for damage in list(report.damage):
        if not any(damage.start <= start < damage.end for start in starts):
            report.damage.remove(damage)
            report.repaired.append(f'{damage.what} at bytes {damage.start}-{damage.end}, '
                                   'between the indexed records: only message indexes')


def _register(writer: BagWriter, channel: fmt.ChannelRecord,
              schemas: Dict[int, fmt.SchemaRecord]) -> int:
    schema = schemas.get(channel.schema_id)
    profiles = profiles_from_yaml(channel.metadata.get('offered_qos_profiles', ''))
    return writer.add_channel(channel.topic, schema.name if schema else '',
                              schema.data.decode() if schema else None, profiles,
                              channel.metadata.get('topic_type_hash', ''))


def _account(report: RecoveryReport, summary: _Summary,
             channels: Dict[int, fmt.ChannelRecord], counts: Dict[int, List[int]],
             orphans: Dict[int, int]) -> None:
    """Fill the per-topic account: recovered, lost, the lost time spans."""
    def account(channel_id: int) -> TopicAccount:
        channel = channels.get(channel_id)
        name = channel.topic if channel else f'(channel {channel_id}, definition lost)'
        return report.topics.setdefault(name, TopicAccount())
    for channel_id in channels:
        account(channel_id)
    for channel_id, (count, first, last) in counts.items():
        entry = account(channel_id)
        entry.recovered, entry.first_ns, entry.last_ns = count, first, last
    report.messages = sum(counts[c][0] for c in counts)
    report.channels = len(channels)
    for channel_id, count in orphans.items():
        account(channel_id).lost += count
    for damage in report.damage:
        for channel_id, times in damage.lost.items():
            entry = account(channel_id)
            entry.lost += len(times)
            entry.lost_spans.append((min(times), max(times)))
    if summary.valid and summary.statistics is not None:
        # A finished file says how many messages of each topic it held: the rest is lost.
        for channel_id, total in summary.statistics.channel_message_counts.items():
            account(channel_id).lost = total - (counts[channel_id][0]
                                                if channel_id in counts else 0)
        for damage in report.damage:
            if damage.counted:
                continue
            for index in summary.chunk_indexes:
                if damage.start <= index.chunk_start_offset < damage.end:
                    for channel_id in index.message_index_offsets:
                        account(channel_id).lost_spans.append(
                            (index.message_start_time, index.message_end_time))
            damage.counted = True
    for entry in report.topics.values():
        entry.lost_spans = _merge(entry.lost_spans)


def _merge(spans: List[Tuple[int, int]]) -> List[Tuple[int, int]]:
    merged: List[Tuple[int, int]] = []
    for start, end in sorted(spans):
        if merged and start <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], end))
        else:
            merged.append((start, end))
    return merged


def recover(source: str, destination: str) -> RecoveryReport:
    """
    Write the intact records of ``source`` (a possibly cut or damaged recording) as an MCAP.

    A chunk is used whole or not at all (its length, decompression and CRC are checked);
    damaged bytes are skipped to the next valid record, so later chunks are kept.
    """
    return scan(source, destination)


def diagnose(path: str) -> str:
    """Return one sentence saying what is wrong with a recording (or that nothing is)."""
    report = scan(path)
    return describe(report).split('\n', 1)[0]


def _time(ns: int) -> str:
    moment = datetime.datetime.fromtimestamp(ns * 1e-9, datetime.timezone.utc)
    return moment.strftime('%Y-%m-%dT%H:%M:%S.%f')[:-3] + 'Z'


def describe(report: RecoveryReport) -> str:
    """Return the account of a scan, for people: first line the verdict."""
    if not report.damage:
        state = ('intact' if report.complete else
                 'not finished (no footer: the writer was stopped before it closed the file), '
                 'but every record in it is intact')
        if report.repaired:
            state += f' but for its indexes ({report.repaired[0]}: a copy rebuilds them)'
        lines = [f'{report.source}: {state}: {report.messages} messages on '
                 f'{report.channels} topics']
    else:
        regions = '; '.join(f'{d.what} at bytes {d.start}-{d.end}' for d in report.damage[:3])
        more = f' and {len(report.damage) - 3} more' if len(report.damage) > 3 else ''
        uncounted = ' and more, uncounted' if report.uncounted else ''
        lines = [f'{report.source}: DAMAGED: {regions}{more}; {report.lost_messages} '
                 f'messages lost{uncounted}, {report.messages} recovered']
    times = [a.first_ns for a in report.topics.values() if a.first_ns is not None]
    times += [s for a in report.topics.values() for s, _ in a.lost_spans]
    times += [d.start_ns for d in report.damage if d.start_ns is not None]
    origin = min(times, default=0)

    def seconds(ns: int) -> str:
        return f'{(ns - origin) * 1e-9:.3f}'
    if origin:
        lines.append(f'times in s from the first message, at {_time(origin)}')
    lines.append(f'  {"topic":40s} {"recovered":>9s} {"lost":>6s}  lost between')
    for topic, account in sorted(report.topics.items()):
        spans = ', '.join(f'{seconds(s)}-{seconds(e)}' for s, e in account.lost_spans)
        lines.append(f'  {topic:40s} {account.recovered:9d} {account.lost:6d}  {spans}')
    for damage in report.uncounted:
        span = (f', messages logged {seconds(damage.start_ns)}-{seconds(damage.end_ns)}'
                if damage.start_ns is not None else '')
        lines.append(f'  uncounted: {damage.what} at bytes {damage.start}-{damage.end}{span}')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """Check a recording, or recover it into a new file; exit 0 intact, 1 lost, 2 unreadable."""
    parser = argparse.ArgumentParser(
        prog='python -m fes_recording.bag_reader', description=__doc__.split('\n\n')[0],
        epilog='exit status: 0 nothing lost, 1 something lost, 2 not a readable MCAP')
    parser.add_argument('source', help='the recording (an MCAP file, possibly cut or damaged)')
    parser.add_argument('destination', nargs='?',
                        help='the MCAP to write with everything intact (omit: only check)')
    args = parser.parse_args(argv)
    if args.destination and os.path.abspath(args.destination) == os.path.abspath(args.source):
        print('the destination must not be the source', file=sys.stderr)
        return 2
    try:
        report = scan(args.source, args.destination)
    except OSError as error:
        print(f'{args.source}: {error.strerror or error}', file=sys.stderr)
        return 2
    if report.messages == 0 and report.channels == 0 and report.damage and \
            report.damage[0].start == 0:
        print(f'{args.source}: not an MCAP recording ({report.damage[0].what})',
              file=sys.stderr)
        return 2
    print(describe(report))
    if args.destination:
        print(f'wrote {args.destination}: {report.messages} messages on {report.channels} '
              f'topics, {report.metadata} metadata records')
    return 1 if report.lost_anything else 0
