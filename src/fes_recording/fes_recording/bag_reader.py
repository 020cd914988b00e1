"""
Read recorded sessions: raw or decoded messages, channels and metadata, from MCAP files.

A recording is one ``.mcap`` file or a rosbag2 bag directory of split files (``<name>_0.mcap``,
``<name>_1.mcap``, ...). Messages come in log-time order across chunks and files. Only the
chunks that hold a wanted topic are decompressed, and in them only the wanted messages are read
(the message indexes after each chunk say where they are), so reading four topics of 28 costs
little more than those four.

A file that is not a complete MCAP (cut by a crash, or damaged) raises BagError, which names
the problem (fes_recording.bag_recovery.diagnose) and the command that recovers what is left.
"""

import contextlib
import heapq
import mmap
import os
import pathlib
import struct
import tempfile
from typing import Callable, Dict, Iterable, Iterator, List, NamedTuple, Optional, Sequence, Tuple
import zlib

from fes_common.parameter_files import load_yaml
from fes_recording import mcap_format as fmt
from fes_recording import rosbag2_metadata
import lz4.frame
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import zstandard

RECOVERY_COMMAND = 'python -m fes_recording.bag_reader'


class BagError(Exception):
    """A recording that cannot be read as it is: the message says why and what to do."""


class RawMessage(NamedTuple):
    """One recorded message, undecoded."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


class TopicBlock(NamedTuple):
    """
    Every message of one topic, for decoding together: log times and data, in log-time order.

    ``stacks`` holds the data as 2-D byte arrays, one per message length: (the positions of
    those messages in log-time order, an array of one row per message).
    """

    log_ns: np.ndarray
    stacks: List[Tuple[np.ndarray, np.ndarray]]

    @property
    def count(self) -> int:
        return len(self.log_ns)


class TopicInfo(NamedTuple):
    """A recorded channel: its type, schema and channel metadata."""

    type_name: str
    schema_encoding: str
    schema_text: Optional[str]      # None for a channel recorded without schema
    metadata: Dict[str, str]


def recovery_hint(path: str) -> str:
    """Return the command that recovers a damaged or cut recording."""
    source = pathlib.Path(path)
    fixed = source.with_name(source.stem + '_recovered.mcap')
    return f'recover what it holds with: {RECOVERY_COMMAND} {source} {fixed}'


def bag_error(path: str, problem: str) -> BagError:
    """Return the BagError of ``path``: the problem, the diagnosis, the recovery command."""
    from fes_recording.bag_recovery import diagnose
    try:
        found = diagnose(path)
    except OSError as error:
        found = str(error)
    return BagError(f'{path}: {problem}. {found}; {recovery_hint(path)}')


def bag_files(path: str) -> List[str]:
    """
    Return the MCAP files of a recording: the file itself, or a bag directory's files in order.

    A directory's order is its ``metadata.yaml`` (``relative_file_paths``) if it has one, else
    the split index in ``<name>_<index>.mcap``.
    """
    root = pathlib.Path(path)
    if not root.is_dir():
        if not root.exists():
            raise FileNotFoundError(f'{path} does not exist')
        return [str(root)]
    listed = root / rosbag2_metadata.METADATA_FILE
    if listed.exists():
        info = (load_yaml(listed.read_text()) or {}).get(rosbag2_metadata.BAG_FILE_KEY, {})
        names = [pathlib.PurePath(p).name for p in info.get('relative_file_paths', [])]
        files = [root / name for name in names if (root / name).exists()]
    else:
        def index(file: pathlib.Path) -> int:
            tail = file.stem.rsplit('_', 1)[-1]
            return int(tail) if tail.isdigit() else -1
        files = sorted(root.glob('*.mcap'), key=lambda f: (index(f), f.name))
    if not files:
        raise FileNotFoundError(f'{path} is a directory without MCAP files')
    return [str(f) for f in files]


def is_complete(path: str) -> bool:
    """Return whether every file of the recording ends with the MCAP magic (finished cleanly)."""
    for file in bag_files(path):
        with open(file, 'rb') as stream:
            stream.seek(0, 2)
            if stream.tell() < 2 * len(fmt.MAGIC):
                return False
            stream.seek(-len(fmt.MAGIC), 2)
            if stream.read() != fmt.MAGIC:
                return False
    return True


class McapFile:
    """One complete MCAP file: its summary (schemas, channels, chunk indexes) and its data."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._zstd = zstandard.ZstdDecompressor()
        with open(path, 'rb') as stream:
            size = os.fstat(stream.fileno()).st_size
            if size < 2 * len(fmt.MAGIC) + fmt.FOOTER_SIZE:
                raise bag_error(path, 'too short to be a finished MCAP file')
            self.data = mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            self._read_summary(size)
        except (fmt.FormatError, IndexError) as error:
            raise bag_error(path, f'its summary is not readable ({error})') from None

    def _read_summary(self, size: int) -> None:
        data = self.data
        if data[:len(fmt.MAGIC)] != fmt.MAGIC:
            raise bag_error(self.path, 'it does not start with the MCAP magic')
        if data[size - len(fmt.MAGIC):] != fmt.MAGIC:
            raise bag_error(self.path, 'it does not end with the MCAP magic (not finished)')
        footer_at = size - len(fmt.MAGIC) - fmt.FOOTER_SIZE
        opcode, length = fmt.RECORD_PREFIX.unpack_from(data, footer_at)
        if opcode != fmt.OP_FOOTER or length != fmt.FOOTER_CONTENT.size:
            raise bag_error(self.path, 'its footer is damaged')
        summary_start, _, summary_crc = fmt.FOOTER_CONTENT.unpack_from(
            data, footer_at + fmt.RECORD_PREFIX.size)
        if summary_start == 0:
            raise bag_error(self.path, 'it has no summary (no chunk index to read it by)')
        if summary_crc and zlib.crc32(data[summary_start:footer_at + fmt.RECORD_PREFIX.size
                                           + 16]) != summary_crc:
            raise bag_error(self.path, 'its summary fails its CRC')
        self.schemas: Dict[int, fmt.SchemaRecord] = {}
        self.channels: Dict[int, fmt.ChannelRecord] = {}
        self.chunk_indexes: List[fmt.ChunkIndexRecord] = []
        self.metadata_indexes: List[Tuple[int, int, str]] = []
        self.statistics: Optional[fmt.StatisticsRecord] = None
        position = summary_start
        unpack = fmt.RECORD_PREFIX.unpack_from
        while position < footer_at:
            opcode, length = unpack(data, position)
            start = position + fmt.RECORD_PREFIX.size
            position = start + length
            if opcode == fmt.OP_CHUNK_INDEX:
                self.chunk_indexes.append(fmt.read_chunk_index(fmt.Cursor(data, start, position)))
            elif opcode == fmt.OP_SCHEMA:
                schema = fmt.read_schema(fmt.Cursor(data, start, position))
                self.schemas[schema.schema_id] = schema
            elif opcode == fmt.OP_CHANNEL:
                channel = fmt.read_channel(fmt.Cursor(data, start, position))
                self.channels[channel.channel_id] = channel
            elif opcode == fmt.OP_METADATA_INDEX:
                self.metadata_indexes.append(fmt.read_metadata_index(
                    fmt.Cursor(data, start, position)))
            elif opcode == fmt.OP_STATISTICS:
                self.statistics = fmt.read_statistics(fmt.Cursor(data, start, position))

    def type_name(self, channel_id: int) -> str:
        schema = self.schemas.get(self.channels[channel_id].schema_id)
        return schema.name if schema else ''

    def metadata(self) -> Dict[str, Dict[str, str]]:
        """Return every metadata record by name (a later record of a name wins)."""
        records: Dict[str, Dict[str, str]] = {}
        for offset, length, _ in self.metadata_indexes:
            opcode, content = fmt.RECORD_PREFIX.unpack_from(self.data, offset)
            if opcode != fmt.OP_METADATA:
                raise bag_error(self.path, f'its metadata index points at no metadata ({offset})')
            start = offset + fmt.RECORD_PREFIX.size
            name, entries = fmt.read_metadata(fmt.Cursor(self.data, start, start + content))
            records[name] = entries
        return records

    def chunk_records(self, index: fmt.ChunkIndexRecord) -> bytes:
        """Return the uncompressed records of one chunk, checked against its CRC."""
        start = index.chunk_start_offset + fmt.RECORD_PREFIX.size
        try:
            header = fmt.read_chunk_header(fmt.Cursor(self.data, start,
                                                      start + index.chunk_length))
            compressed = self.data[header.records_start:
                                   header.records_start + header.records_length]
            if header.compression == 'zstd':
                records = self._zstd.decompress(compressed,
                                                max_output_size=header.uncompressed_size)
            elif header.compression == 'lz4':
                records = lz4.frame.decompress(compressed)
            elif header.compression == '':
                records = compressed
            else:
                raise fmt.FormatError(f"unknown compression '{header.compression}'")
        except (fmt.FormatError, zstandard.ZstdError, RuntimeError) as error:
            raise bag_error(self.path, f'the chunk at byte {index.chunk_start_offset} is '
                            f'damaged ({error})') from None
        if len(records) != header.uncompressed_size or (
                header.uncompressed_crc and zlib.crc32(records) != header.uncompressed_crc):
            raise bag_error(self.path, f'the chunk at byte {index.chunk_start_offset} fails its '
                            'CRC')
        return records

    def message_offsets(self, index: fmt.ChunkIndexRecord, channel_ids: Iterable[int]
                        ) -> Optional[List[Tuple[int, int, int]]]:
        """Return (offset, channel, log time) of the chunk's messages of ``channel_ids``."""
        if not index.message_index_offsets:
            return None             # no message index: the caller walks the chunk
        found: List[Tuple[int, int, int]] = []
        for channel_id in channel_ids:
            at = index.message_index_offsets.get(channel_id)
            if at is None:
                continue
            entries = np.frombuffer(self.message_index_entries(at), '<u8').reshape(-1, 2)
            found.extend((offset, channel_id, log_time)
                         for log_time, offset in entries.tolist())
        return found

    def message_index_entries(self, at: int) -> bytes:
        """Return the (log time, offset) entries of the message index record at ``at``."""
        opcode, length = fmt.RECORD_PREFIX.unpack_from(self.data, at)
        start = at + fmt.RECORD_PREFIX.size
        size = int.from_bytes(self.data[start + 2:start + 6], 'little') if length >= 6 else -1
        if opcode != fmt.OP_MESSAGE_INDEX or size % 16 or size + 6 > length:
            raise bag_error(self.path, f'the message index at byte {at} is damaged')
        return self.data[start + 6:start + 6 + size]

    def close(self) -> None:
        self.data.close()


def _chunk_messages(file: McapFile, index: fmt.ChunkIndexRecord, channel_ids: Dict[int, str],
                    order: int) -> List[tuple]:
    """Return (log time, order, offset, message) of the wanted messages of one chunk."""
    expected = file.message_offsets(index, channel_ids)
    if expected is not None and not expected:
        return []
    records = file.chunk_records(index)
    if expected is None:        # no message index: walk every record of the chunk
        expected, position = [], 0
        while position + fmt.RECORD_PREFIX.size <= len(records):
            opcode, length = fmt.RECORD_PREFIX.unpack_from(records, position)
            if opcode == fmt.OP_MESSAGE:
                expected.append((position, None, None))
            position += fmt.RECORD_PREFIX.size + length
    found = []
    unpack = fmt.MESSAGE_PREFIX.unpack_from
    header = fmt.MESSAGE_PREFIX.size
    for offset, want_channel, want_time in expected:
        try:
            opcode, length, channel_id, sequence, log_time, publish_time = unpack(records, offset)
        except struct.error:
            opcode = None
        if opcode != fmt.OP_MESSAGE or want_channel not in (None, channel_id) or \
                want_time not in (None, log_time):
            raise _index_error(file, index)
        topic = channel_ids.get(channel_id)
        if topic is not None:
            found.append((log_time, order, offset, RawMessage(
                topic, file.type_name(channel_id), log_time, publish_time, sequence,
                records[offset + header:offset + fmt.RECORD_PREFIX.size + length])))
    return found


def _index_error(file: McapFile, index: fmt.ChunkIndexRecord) -> BagError:
    return bag_error(file.path, f'a message index of the chunk at byte '
                     f'{index.chunk_start_offset} does not match the chunk (damaged)')


def _gather(records: np.ndarray, starts: np.ndarray, size: int) -> np.ndarray:
    """Return the ``size`` bytes at each of ``starts`` as rows (BagError if past the end)."""
    if len(starts) and (int(starts.max()) + size > len(records) or int(starts.min()) < 0):
        raise BagError('a message index points outside its chunk (damaged): '
                       f'{RECOVERY_COMMAND} rebuilds the indexes')
    if not len(starts):
        return np.zeros((0, size), records.dtype)
    # Rows of a sliding-window view (no copy) rather than an index array of len(starts) * size.
    return np.lib.stride_tricks.sliding_window_view(records, size)[starts]


def _topic_block(records: np.ndarray, entries: List[tuple]) -> TopicBlock:
    """
    Gather one topic's messages from the joined chunk records.

    ``entries`` holds, per chunk in file order, its message index entries for the topic, where
    that chunk's records start in ``records``, the channel id, the file and the chunk index.
    Each entry must point at a message record of its channel with its log time (message
    indexes have no CRC of their own).
    """
    if not entries:
        return TopicBlock(np.zeros(0, np.int64), [])
    counts = [len(e[0]) // 16 for e in entries]
    index = np.frombuffer(b''.join(e[0] for e in entries), '<u8').reshape(-1, 2)
    bases = np.repeat(np.array([e[1] for e in entries], np.int64), counts)
    channels = np.repeat(np.array([e[2] for e in entries], np.uint16), counts)
    offsets = index[:, 1].astype(np.int64) + bases
    heads = _gather(records, offsets, fmt.MESSAGE_PREFIX.size)
    valid = (heads[:, 0] == fmt.OP_MESSAGE) & (
        np.ascontiguousarray(heads[:, 9:11]).view('<u2')[:, 0] == channels) & (
        np.ascontiguousarray(heads[:, 15:23]).view('<u8')[:, 0] == index[:, 0])
    if not valid.all():
        first = int(np.flatnonzero(~valid)[0])
        chunk = int(np.searchsorted(np.cumsum(counts), first, side='right'))
        raise _index_error(entries[chunk][3], entries[chunk][4])
    lengths = np.ascontiguousarray(heads[:, 1:9]).view('<u8')[:, 0].astype(np.int64) - \
        fmt.MESSAGE_FIELDS_SIZE
    order = np.argsort(index[:, 0], kind='stable')         # log time; ties: file order
    log_ns = index[order, 0].astype(np.int64)
    offsets, lengths = offsets[order], lengths[order]
    stacks = []
    for length in np.unique(lengths).tolist():
        chosen = np.flatnonzero(lengths == length)
        stacks.append((chosen, _gather(records, offsets[chosen] + fmt.MESSAGE_PREFIX.size,
                                       length)))
    return TopicBlock(log_ns, stacks)


def _block_from_messages(messages: List[RawMessage]) -> TopicBlock:
    """Return a TopicBlock of messages already read one by one (files without indexes)."""
    by_length: Dict[int, List[int]] = {}
    for number, message in enumerate(messages):
        by_length.setdefault(len(message.data), []).append(number)
    stacks = [(np.array(numbers), np.frombuffer(b''.join(messages[i].data for i in numbers),
                                                np.uint8).reshape(len(numbers), length))
              for length, numbers in by_length.items()]
    return TopicBlock(np.array([m.log_time_ns for m in messages], np.int64), stacks)


class Recording:
    """
    A recording opened for reading: its files, channels and metadata, and its messages.

    Use as a context manager (the files are memory-mapped until it closes).
    """

    def __init__(self, path: str) -> None:
        self.path = path
        try:
            names = bag_files(path)
        except FileNotFoundError as error:
            raise BagError(str(error)) from None
        self.files: List[McapFile] = []
        try:
            for name in names:
                self.files.append(McapFile(name))
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> 'Recording':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        for file in self.files:
            file.close()
        self.files = []

    def channels(self) -> Dict[str, TopicInfo]:
        """Return the channels by topic (the first file that has a topic defines it)."""
        found: Dict[str, TopicInfo] = {}
        for file in self.files:
            for channel in file.channels.values():
                if channel.topic not in found:
                    schema = file.schemas.get(channel.schema_id)
                    found[channel.topic] = TopicInfo(
                        schema.name if schema else '', schema.encoding if schema else '',
                        schema.data.decode() if schema else None, dict(channel.metadata))
        return found

    def metadata(self) -> Dict[str, Dict[str, str]]:
        """Return every metadata record by name (a later file's wins)."""
        records: Dict[str, Dict[str, str]] = {}
        for file in self.files:
            records.update(file.metadata())
        return records

    def messages(self, topics: Optional[Iterable[str]] = None) -> Iterator[RawMessage]:
        """Yield the messages of ``topics`` (all: None) in log-time order, ties in file order."""
        wanted = None if topics is None else set(topics)
        chunks = []
        for number, file in enumerate(self.files):
            ids = {i: c.topic for i, c in file.channels.items()
                   if wanted is None or c.topic in wanted}
            if not ids:
                continue
            for index in file.chunk_indexes:
                if not index.message_index_offsets or any(
                        i in index.message_index_offsets for i in ids):
                    chunks.append((index.message_start_time, number,
                                   index.chunk_start_offset, file, index, ids))
        chunks.sort(key=lambda c: c[:3])
        heap: List[tuple] = []
        next_chunk = 0
        while next_chunk < len(chunks) or heap:
            # A message is due once no chunk still unread can hold an earlier one.
            while next_chunk < len(chunks) and (not heap or chunks[next_chunk][0] <= heap[0][0]):
                _, _, _, file, index, ids = chunks[next_chunk]
                for item in _chunk_messages(file, index, ids, next_chunk):
                    heapq.heappush(heap, item)
                next_chunk += 1
            yield heapq.heappop(heap)[3]

    def topic_blocks(self, topics: Sequence[str]) -> Dict[str, TopicBlock]:
        """
        Return every message of each of ``topics`` as a TopicBlock, without Python per message.

        Each chunk that holds one of the topics is decompressed once; the records of all of them
        are joined, and each topic's messages gathered from them by numpy at the offsets its
        message indexes give. Equal log times keep file order, as in ``messages()``.
        """
        records: List[bytes] = []
        size = 0
        entries: Dict[str, List[Tuple[bytes, int]]] = {t: [] for t in topics}
        for file in self.files:
            ids = {i: c.topic for i, c in file.channels.items() if c.topic in entries}
            if not ids:
                continue
            chunks = []
            for index in file.chunk_indexes:
                offsets = index.message_index_offsets
                if not offsets:
                    # No message indexes (another writer): read message by message.
                    return {t: _block_from_messages(list(self.messages([t]))) for t in topics}
                wanted = [(ids[i], at) for i, at in offsets.items() if i in ids]
                if wanted:
                    chunks.append((index.message_start_time, index.chunk_start_offset, index,
                                   wanted))
            chunks.sort(key=lambda c: c[:2])
            for _, _, index, wanted in chunks:
                records.append(file.chunk_records(index))
                for topic, at in wanted:
                    channel_id = next(i for i, a in index.message_index_offsets.items()
                                      if a == at)
                    entries[topic].append((file.message_index_entries(at), size, channel_id,
                                           file, index))
                size += len(records[-1])
        joined = np.frombuffer(b''.join(records), np.uint8)
        return {topic: _topic_block(joined, entries[topic]) for topic in topics}

    def topics(self, topics: Sequence[str]) -> Dict[str, List[RawMessage]]:
        """Return the messages of ``topics`` by topic, each list in log-time order."""
        found: Dict[str, List[RawMessage]] = {topic: [] for topic in topics}
        for message in self.messages(topics):
            found[message.topic].append(message)
        return found


def iter_raw(path: str, topics: Optional[Iterable[str]] = None) -> Iterator[RawMessage]:
    """Yield the messages of a recording in log-time order (equal times: file order)."""
    with Recording(path) as recording:
        yield from recording.messages(topics)


def decoders(recording: Recording) -> Dict[str, Callable[[bytes], object]]:
    """Return the mcap_ros2 decoder of each topic that was recorded with a schema."""
    found = {}
    factory = DecoderFactory()
    for number, (topic, info) in enumerate(recording.channels().items(), start=1):
        if info.schema_text is not None:
            # The factory caches a decoder by schema id: one id per topic.
            schema = Schema(id=number, name=info.type_name, encoding=info.schema_encoding,
                            data=info.schema_text.encode())
            found[topic] = factory.decoder_for('cdr', schema)
    return found


def iter_decoded(path: str, topics: Optional[Iterable[str]] = None
                 ) -> Iterator[Tuple[str, int, object]]:
    """Yield (topic, log time ns, decoded message) with the mcap_ros2 decoder of each schema."""
    with Recording(path) as recording:
        decoders_by_topic = decoders(recording)
        for message in recording.messages(topics):
            decode = decoders_by_topic.get(message.topic)
            if decode is None:
                raise BagError(f'{path}: {message.topic} was recorded without a schema')
            yield message.topic, message.log_time_ns, decode(message.data)


def read_metadata(path: str) -> Dict[str, Dict[str, str]]:
    """Return every metadata record of a recording, by name (a later file's wins)."""
    with Recording(path) as recording:
        return recording.metadata()


def read_channels(path: str) -> Dict[str, TopicInfo]:
    """Return the channels of a recording by topic."""
    with Recording(path) as recording:
        return recording.channels()


@contextlib.contextmanager
def snapshot(path: str) -> Iterator[Optional[str]]:
    """
    Yield a finished copy of a recording in progress (None if it does not exist yet).

    The copy holds what the writer has flushed so far (its complete chunks), read with
    ``bag_recovery.recover()``; it is deleted afterwards. For watching a live recording.
    """
    from fes_recording.bag_recovery import recover
    if not os.path.exists(path):
        yield None
        return
    handle, copy = tempfile.mkstemp(suffix='.mcap', dir=os.path.dirname(path) or None)
    os.close(handle)
    try:
        recover(path, copy)
        yield copy
    finally:
        os.remove(copy)


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m fes_recording.bag_reader SRC [DST]``: see fes_recording.bag_recovery."""
    from fes_recording.bag_recovery import main as recovery_main
    return recovery_main(argv)


if __name__ == '__main__':
    import sys
    sys.exit(main())
