"""
The MCAP records this package writes and reads, packed and unpacked with ``struct``.

One home for the byte layouts of the MCAP specification (https://mcap.dev/spec): a record is an
opcode (uint8), a content length (uint64) and the content; integers are little-endian, a string
is a uint32 byte length and UTF-8, a map a uint32 byte length and its entries. The writer, the
fast reader and the recovery scan use these functions, so that they agree byte for byte; the
``mcap`` and ``rosbags`` libraries read the result independently (the tests check that).
"""

import dataclasses
import struct
from typing import Dict, List, Tuple

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F
OPCODES = frozenset(range(OP_HEADER, OP_DATA_END + 1))

RECORD_PREFIX = struct.Struct('<BQ')                   # opcode, content length
# A message record up to its data: prefix, channel id, sequence, log time, publish time.
MESSAGE_PREFIX = struct.Struct('<BQHIQQ')
MESSAGE_FIELDS_SIZE = 2 + 4 + 8 + 8
CHUNK_TIMES = struct.Struct('<QQQI')                   # start, end, uncompressed size, crc
FOOTER_CONTENT = struct.Struct('<QQI')                 # summary start, summary offsets, crc
FOOTER_SIZE = RECORD_PREFIX.size + FOOTER_CONTENT.size
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')


class FormatError(ValueError):
    """Bytes that are not the MCAP record they should be."""


def record(opcode: int, content: bytes) -> bytes:
    """Return a whole record: opcode, length and content."""
    return RECORD_PREFIX.pack(opcode, len(content)) + content


def string(text: str) -> bytes:
    """Return an MCAP string: uint32 byte length and UTF-8."""
    data = text.encode()
    return _U32.pack(len(data)) + data


def string_map(entries: Dict[str, str]) -> bytes:
    """Return an MCAP map<string, string>."""
    body = b''.join(string(k) + string(v) for k, v in entries.items())
    return _U32.pack(len(body)) + body


class Cursor:
    """Read the fields of one record's content in order; FormatError past its end."""

    def __init__(self, data: bytes, start: int = 0, end: int = -1) -> None:
        self.data = data
        self.position = start
        self.end = len(data) if end < 0 else end

    def take(self, size: int) -> int:
        """Return the position of the next ``size`` bytes and move past them."""
        start = self.position
        if start + size > self.end:
            raise FormatError(f'field of {size} bytes runs past the end of its record')
        self.position = start + size
        return start

    def u16(self) -> int:
        return _U16.unpack_from(self.data, self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack_from(self.data, self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack_from(self.data, self.take(8))[0]

    def raw(self, size: int) -> bytes:
        start = self.take(size)
        return bytes(self.data[start:start + size])

    def string(self) -> str:
        size = self.u32()
        try:
            return self.raw(size).decode()
        except UnicodeDecodeError as error:
            raise FormatError(f'string is not UTF-8: {error}') from None

    def string_map(self) -> Dict[str, str]:
        size = self.u32()
        end = self.position + size
        if end > self.end:
            raise FormatError('map runs past the end of its record')
        entries = {}
        while self.position < end:
            key = self.string()
            entries[key] = self.string()
        if self.position != end:
            raise FormatError('map entries do not fill the map')
        return entries


@dataclasses.dataclass
class SchemaRecord:
    schema_id: int
    name: str
    encoding: str
    data: bytes


@dataclasses.dataclass
class ChannelRecord:
    channel_id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: Dict[str, str]


@dataclasses.dataclass
class ChunkHeader:
    """A chunk record without its compressed records; ``records_start`` indexes the file."""

    message_start_time: int
    message_end_time: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records_start: int
    records_length: int


@dataclasses.dataclass
class ChunkIndexRecord:
    message_start_time: int
    message_end_time: int
    chunk_start_offset: int
    chunk_length: int
    message_index_offsets: Dict[int, int]
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int


@dataclasses.dataclass
class StatisticsRecord:
    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: Dict[int, int]


def schema_content(schema: SchemaRecord) -> bytes:
    return (_U16.pack(schema.schema_id) + string(schema.name) + string(schema.encoding)
            + _U32.pack(len(schema.data)) + schema.data)


def read_schema(cursor: Cursor) -> SchemaRecord:
    schema_id = cursor.u16()
    name = cursor.string()
    encoding = cursor.string()
    return SchemaRecord(schema_id, name, encoding, cursor.raw(cursor.u32()))


def channel_content(channel: ChannelRecord) -> bytes:
    return (_U16.pack(channel.channel_id) + _U16.pack(channel.schema_id) + string(channel.topic)
            + string(channel.message_encoding) + string_map(channel.metadata))


def read_channel(cursor: Cursor) -> ChannelRecord:
    channel_id = cursor.u16()
    schema_id = cursor.u16()
    topic = cursor.string()
    encoding = cursor.string()
    return ChannelRecord(channel_id, schema_id, topic, encoding, cursor.string_map())


def chunk_content_prefix(start: int, end: int, uncompressed_size: int, crc: int,
                         compression: str, records_length: int) -> bytes:
    """Return a chunk's content up to its records (which follow: ``records_length`` bytes)."""
    return (CHUNK_TIMES.pack(start, end, uncompressed_size, crc) + string(compression)
            + _U64.pack(records_length))


def read_chunk_header(cursor: Cursor) -> ChunkHeader:
    start, end, size, crc = (cursor.u64(), cursor.u64(), cursor.u64(), cursor.u32())
    compression = cursor.string()
    length = cursor.u64()
    records_start = cursor.take(length)
    return ChunkHeader(start, end, size, crc, compression, records_start, length)


def message_index_content(channel_id: int, entries: List[int]) -> bytes:
    """Return a message index: ``entries`` is the flat list log_time, offset, log_time, ..."""
    return (_U16.pack(channel_id) + _U32.pack(8 * len(entries))
            + struct.pack(f'<{len(entries)}Q', *entries))


def read_message_index(cursor: Cursor) -> Tuple[int, List[Tuple[int, int]]]:
    """Return (channel id, [(log time, offset in the uncompressed chunk)])."""
    channel_id = cursor.u16()
    size = cursor.u32()
    if size % 16:
        raise FormatError('message index entries are not 16 bytes each')
    start = cursor.take(size)
    flat = struct.unpack_from(f'<{size // 8}Q', cursor.data, start)
    return channel_id, list(zip(flat[0::2], flat[1::2]))


def chunk_index_content(index: ChunkIndexRecord) -> bytes:
    offsets = b''.join(_U16.pack(k) + _U64.pack(v) for k, v in index.message_index_offsets.items())
    return (struct.pack('<QQQQ', index.message_start_time, index.message_end_time,
                        index.chunk_start_offset, index.chunk_length)
            + _U32.pack(len(offsets)) + offsets + _U64.pack(index.message_index_length)
            + string(index.compression)
            + struct.pack('<QQ', index.compressed_size, index.uncompressed_size))


_CHUNK_INDEX_HEAD = struct.Struct('<QQQQI')
_U64_U32 = struct.Struct('<QI')


# The chunk index of a chunk of one channel (as this package writes them), by the length of
# its compression name: one struct call reads it whole.
_ONE_CHANNEL_INDEX = {size: struct.Struct(f'<QQQQIHQQI{size}sQQ') for size in (0, 3, 4)}


def read_chunk_index(cursor: Cursor) -> ChunkIndexRecord:
    """Read a chunk index with as few struct calls as its layout allows (a file has many)."""
    data, at, end = cursor.data, cursor.position, cursor.end
    layout = _ONE_CHANNEL_INDEX.get(end - at - 74)
    if layout is not None:
        fields = layout.unpack_from(data, at)
        if fields[4] == 10 and fields[8] == end - at - 74:
            cursor.position = end
            try:
                compression = fields[9].decode()
            except UnicodeDecodeError as error:
                raise FormatError(f'chunk index: {error}') from None
            return ChunkIndexRecord(fields[0], fields[1], fields[2], fields[3],
                                    {fields[5]: fields[6]}, fields[7], compression,
                                    fields[10], fields[11])
    try:
        start, stop, offset, length, size = _CHUNK_INDEX_HEAD.unpack_from(data, at)
        if size % 10 or at + 36 + size + 12 > end:
            raise FormatError('chunk index offsets are not 10 bytes each, or run past its end')
        entries = struct.unpack_from('<' + 'HQ' * (size // 10), data, at + 36)
        index_length, compression_size = _U64_U32.unpack_from(data, at + 36 + size)
        tail = at + 36 + size + 12
        compression = bytes(data[tail:tail + compression_size]).decode()
        compressed, uncompressed = struct.unpack_from('<QQ', data, tail + compression_size)
    except (struct.error, UnicodeDecodeError) as error:
        raise FormatError(f'chunk index: {error}') from None
    cursor.position = tail + compression_size + 16
    if cursor.position > end:
        raise FormatError('chunk index runs past the end of its record')
    return ChunkIndexRecord(start, stop, offset, length, dict(zip(entries[0::2], entries[1::2])),
                            index_length, compression, compressed, uncompressed)


def statistics_content(stats: StatisticsRecord) -> bytes:
    counts = b''.join(_U16.pack(k) + _U64.pack(v)
                      for k, v in sorted(stats.channel_message_counts.items()))
    return (struct.pack('<QHIIIIQQ', stats.message_count, stats.schema_count,
                        stats.channel_count, stats.attachment_count, stats.metadata_count,
                        stats.chunk_count, stats.message_start_time, stats.message_end_time)
            + _U32.pack(len(counts)) + counts)


def read_statistics(cursor: Cursor) -> StatisticsRecord:
    values = [cursor.u64(), cursor.u16(), cursor.u32(), cursor.u32(), cursor.u32(),
              cursor.u32(), cursor.u64(), cursor.u64()]
    size = cursor.u32()
    counts = {}
    for _ in range(size // 10):
        channel_id = cursor.u16()
        counts[channel_id] = cursor.u64()
    return StatisticsRecord(*values, counts)


def metadata_content(name: str, entries: Dict[str, str]) -> bytes:
    return string(name) + string_map(entries)


def read_metadata(cursor: Cursor) -> Tuple[str, Dict[str, str]]:
    name = cursor.string()
    return name, cursor.string_map()


def metadata_index_content(offset: int, length: int, name: str) -> bytes:
    return struct.pack('<QQ', offset, length) + string(name)


def read_metadata_index(cursor: Cursor) -> Tuple[int, int, str]:
    """Return (offset of the metadata record, its whole length, its name)."""
    return cursor.u64(), cursor.u64(), cursor.string()


def summary_offset_content(opcode: int, start: int, length: int) -> bytes:
    return struct.pack('<BQQ', opcode, start, length)
