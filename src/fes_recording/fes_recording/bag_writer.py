"""
An MCAP writer in rosbag2's ``ros2`` profile: one chunk per topic, flushed to the file often.

Layout: schemas, channels and metadata records are written between chunks as they come (never
inside one, so a damaged chunk cannot take a topic's definition with it). Each topic's messages
collect in an open chunk of that topic alone; when the open chunks hold ``chunk_size_bytes`` of
message data together, or the oldest is ``chunk_interval_s`` old (``maybe_flush()``), every open
chunk is written, each followed by its message index, and handed to the operating system.

Crash safety: a process killed with SIGKILL loses only the open chunks (at most
``chunk_size_bytes`` of messages, or ``chunk_interval_s`` of them): everything before is complete
records, which ``bag_reader.recover()`` turns back into an indexed MCAP.

Why a chunk per topic: a reader that wants a few topics (the offline replay wants four of 28)
decompresses only their chunks. The summary, written at the end, keeps one chunk index per chunk
(about 80 bytes each, held in memory until then); splitting a long session into files
(fes_recording.recording) bounds that memory.

At ``close()`` the file gets the summary, the footer and the ``rosbag2`` metadata record that
``ros2 bag info`` reads (fes_recording.rosbag2_metadata).
"""

import os
import time
from typing import Callable, Dict, List, Mapping, Optional, Sequence
import zlib

from fes_recording import mcap_format as fmt
from fes_recording import rosbag2_metadata
from fes_recording.qos_metadata import profiles_to_yaml
import lz4.frame
import zstandard


PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
LIBRARY = 'fes_recording'
COMPRESSIONS = ('none', 'lz4', 'zstd')
# 256 KiB of messages: the whole graph records about 600 KB/s, so chunks close by size about
# every 0.4 s and by age (0.5 s) otherwise.
DEFAULT_CHUNK_SIZE_BYTES = 256 * 1024


class _OpenChunk:
    """The messages of one channel not yet written: records, index, time span."""

    __slots__ = ('records', 'index', 'start', 'end', 'opened_s')

    def __init__(self, opened_s: float) -> None:
        self.records = bytearray()
        self.index: List[int] = []          # log_time, offset, log_time, offset, ...
        self.start = 1 << 64
        self.end = 0
        self.opened_s = opened_s


class BagWriter:
    """Write raw CDR messages of ROS 2 topics to one MCAP file, a chunk per topic."""

    def __init__(self, path: str, chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
                 chunk_interval_s: float = 0.5, compression: str = 'zstd',
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression '{compression}' is not one of {list(COMPRESSIONS)}")
        if chunk_size_bytes <= 0 or chunk_interval_s <= 0.0:
            raise ValueError('chunk_size_bytes and chunk_interval_s must be positive')
        self.path = path
        self._compression = '' if compression == 'none' else compression
        self._zstd = zstandard.ZstdCompressor()
        self._chunk_size_bytes = chunk_size_bytes
        self._chunk_interval_s = chunk_interval_s
        self._monotonic = monotonic
        self._schemas: Dict[str, int] = {}
        self._schema_records: List[bytes] = []
        self._channels: Dict[int, fmt.ChannelRecord] = {}
        self._channel_records: List[bytes] = []
        self._types: Dict[int, str] = {}
        self._qos: Dict[int, List[Mapping[str, object]]] = {}
        self._sequences: Dict[int, int] = {}
        self._counts: Dict[int, int] = {}
        self._open: Dict[int, _OpenChunk] = {}
        self._chunk_indexes: List[bytes] = []
        self._metadata_indexes: List[bytes] = []
        self._pending_bytes = 0
        self._pending_messages = 0
        self.start_ns: Optional[int] = None
        self.end_ns = 0
        self.messages_written = 0
        self.chunks_flushed = 0
        self.closed = False
        self._stream = open(path, 'wb')
        self._offset = 0
        self._emit(fmt.MAGIC + fmt.record(fmt.OP_HEADER, fmt.string(PROFILE)
                                          + fmt.string(LIBRARY)))
        self._stream.flush()

    def _emit(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)

    @property
    def size_bytes(self) -> int:
        """Bytes in the file so far (not counting the open chunks)."""
        return self._offset

    def add_channel(self, topic: str, type_name: str, schema_text: Optional[str],
                    qos_profiles: Sequence[Mapping[str, object]],
                    type_hash: str = '') -> int:
        """
        Register a topic and return its channel id.

        ``type_name`` is ``pkg/msg/Type``; ``schema_text`` its ros2msg definition (None when it
        could not be found: the channel is then written without a schema, as rosbag2 does);
        ``type_hash`` the publishers' type hash (``RIHS01_...``), kept as rosbag2 Jazzy does.
        """
        schema_id = 0
        if schema_text is not None:
            schema_id = self._schemas.get(type_name, 0)
            if schema_id == 0:
                schema_id = len(self._schemas) + 1
                content = fmt.schema_content(fmt.SchemaRecord(
                    schema_id, type_name, SCHEMA_ENCODING, schema_text.encode()))
                self._schemas[type_name] = schema_id
                self._schema_records.append(fmt.record(fmt.OP_SCHEMA, content))
                self._emit(self._schema_records[-1])
        metadata = {'offered_qos_profiles': profiles_to_yaml(qos_profiles)}
        if type_hash:
            metadata['topic_type_hash'] = type_hash
        channel_id = len(self._channels) + 1
        channel = fmt.ChannelRecord(channel_id, schema_id, topic, MESSAGE_ENCODING, metadata)
        self._channels[channel_id] = channel
        self._channel_records.append(fmt.record(fmt.OP_CHANNEL, fmt.channel_content(channel)))
        self._emit(self._channel_records[-1])
        self._stream.flush()
        self._types[channel_id] = type_name
        self._qos[channel_id] = [dict(p) for p in qos_profiles]
        self._sequences[channel_id] = 0
        self._counts[channel_id] = 0
        return channel_id

    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: Optional[int] = None, sequence: Optional[int] = None) -> None:
        """Add one serialized message to its topic's open chunk; write the chunks once full."""
        if sequence is None:
            sequence = self._sequences[channel_id] + 1
        self._sequences[channel_id] = sequence
        chunk = self._open.get(channel_id)
        if chunk is None:
            chunk = self._open[channel_id] = _OpenChunk(self._monotonic())
        records = chunk.records
        chunk.index += (log_time_ns, len(records))
        records += fmt.MESSAGE_PREFIX.pack(
            fmt.OP_MESSAGE, fmt.MESSAGE_FIELDS_SIZE + len(data), channel_id, sequence,
            log_time_ns, log_time_ns if publish_time_ns is None else publish_time_ns)
        records += data
        if log_time_ns < chunk.start:
            chunk.start = log_time_ns
        if log_time_ns > chunk.end:
            chunk.end = log_time_ns
        self._counts[channel_id] += 1
        self.messages_written += 1
        self._pending_messages += 1
        self._pending_bytes += len(data)
        if self._pending_bytes >= self._chunk_size_bytes:
            self.flush()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (name and string key/values) and flush it to the file."""
        content = fmt.metadata_content(name, {str(k): str(v) for k, v in data.items()})
        self._metadata_indexes.append(fmt.record(fmt.OP_METADATA_INDEX, fmt.metadata_index_content(
            self._offset, fmt.RECORD_PREFIX.size + len(content), name)))
        self._emit(fmt.record(fmt.OP_METADATA, content))
        self._stream.flush()

    def maybe_flush(self) -> bool:
        """Write the open chunks if the oldest is ``chunk_interval_s`` old; return whether."""
        if self._open and min(c.opened_s for c in self._open.values()) <= (
                self._monotonic() - self._chunk_interval_s):
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Write every open chunk with its message index, and hand everything to the OS."""
        for channel_id, chunk in sorted(self._open.items(), key=lambda item: item[1].start):
            self._write_chunk(channel_id, chunk)
        self._open.clear()
        self._pending_bytes = 0
        self._pending_messages = 0
        self._stream.flush()

    def _write_chunk(self, channel_id: int, chunk: _OpenChunk) -> None:
        records = bytes(chunk.records)
        if self._compression == 'zstd':
            compressed = self._zstd.compress(records)
        elif self._compression == 'lz4':
            compressed = lz4.frame.compress(records)
        else:
            compressed = records
        if self.start_ns is None or chunk.start < self.start_ns:
            self.start_ns = chunk.start
        self.end_ns = max(self.end_ns, chunk.end)
        chunk_start = self._offset
        prefix = fmt.chunk_content_prefix(chunk.start, chunk.end, len(records),
                                          zlib.crc32(records), self._compression,
                                          len(compressed))
        self._emit(fmt.RECORD_PREFIX.pack(fmt.OP_CHUNK, len(prefix) + len(compressed)) + prefix)
        self._emit(compressed)
        chunk_length = self._offset - chunk_start
        index_start = self._offset
        self._emit(fmt.record(fmt.OP_MESSAGE_INDEX,
                              fmt.message_index_content(channel_id, chunk.index)))
        self._chunk_indexes.append(fmt.record(fmt.OP_CHUNK_INDEX, fmt.chunk_index_content(
            fmt.ChunkIndexRecord(chunk.start, chunk.end, chunk_start, chunk_length,
                                 {channel_id: index_start}, self._offset - index_start,
                                 self._compression, len(compressed), len(records)))))
        self.chunks_flushed += 1

    @property
    def pending_messages(self) -> int:
        """Messages in the open chunks, the most a crash can lose now."""
        return self._pending_messages

    def file_span(self, relative_path: Optional[str] = None) -> rosbag2_metadata.FileSpan:
        """Return this file's entry of the rosbag2 ``files`` list (written messages only)."""
        start = self.start_ns or 0
        return rosbag2_metadata.FileSpan(relative_path or os.path.basename(self.path), start,
                                         self.end_ns - start if self.start_ns else 0,
                                         sum(self._counts.values()) - self._pending_messages)

    def topic_counts(self) -> List[rosbag2_metadata.TopicCount]:
        """Return every registered topic with the messages this file holds of it."""
        return [rosbag2_metadata.TopicCount(c.topic, self._types[i], self._qos[i],
                                            c.metadata.get('topic_type_hash', ''),
                                            self._counts[i])
                for i, c in self._channels.items()]

    def close(self, bag: Optional[Mapping[str, object]] = None) -> None:
        """
        Write the last chunks, the ``rosbag2`` record, the summary and the footer.

        ``bag`` is the rosbag2 BagMetadata to record (a split recording's, covering its earlier
        files too); by default this file's own.
        """
        if self.closed:
            return
        self.flush()
        metadata = bag if bag is not None else rosbag2_metadata.bag_metadata(
            [self.file_span()], self.topic_counts())
        self.add_metadata(rosbag2_metadata.RECORD_NAME,
                          rosbag2_metadata.record_entries(metadata))
        self._emit(fmt.record(fmt.OP_DATA_END, b'\0\0\0\0'))
        summary_start = self._offset
        groups = [(fmt.OP_SCHEMA, self._schema_records),
                  (fmt.OP_CHANNEL, self._channel_records),
                  (fmt.OP_STATISTICS, [fmt.record(fmt.OP_STATISTICS, self._statistics())]),
                  (fmt.OP_CHUNK_INDEX, self._chunk_indexes),
                  (fmt.OP_METADATA_INDEX, self._metadata_indexes)]
        summary = bytearray()
        offsets = bytearray()
        for opcode, records in groups:
            if records:
                group = b''.join(records)
                offsets += fmt.record(fmt.OP_SUMMARY_OFFSET, fmt.summary_offset_content(
                    opcode, summary_start + len(summary), len(group)))
                summary += group
        offsets_start = summary_start + len(summary)
        summary += offsets
        footer_prefix = fmt.RECORD_PREFIX.pack(fmt.OP_FOOTER, fmt.FOOTER_CONTENT.size) + \
            fmt.FOOTER_CONTENT.pack(summary_start, offsets_start, 0)[:16]
        crc = zlib.crc32(footer_prefix, zlib.crc32(summary))
        self._emit(bytes(summary) + footer_prefix + crc.to_bytes(4, 'little') + fmt.MAGIC)
        self._stream.close()
        self.closed = True

    def _statistics(self) -> bytes:
        return fmt.statistics_content(fmt.StatisticsRecord(
            sum(self._counts.values()), len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), self.chunks_flushed, self.start_ns or 0, self.end_ns,
            {i: n for i, n in self._counts.items() if n}))
