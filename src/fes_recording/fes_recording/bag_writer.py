"""
An MCAP writer in rosbag2's ``ros2`` profile, with small chunks flushed to the file.

Crash safety: messages collect in the open chunk, and the chunk is closed and written to the
file (flushed to the operating system) as soon as it holds ``chunk_size_bytes`` of message
data, or when ``maybe_flush()`` finds it older than ``chunk_interval_s``. A process killed with
SIGKILL loses only the open chunk: everything before it is complete records in the file, which
``bag_reader.recover()`` turns back into an indexed MCAP.

Memory: the MCAP summary, written at the end, needs one chunk index per chunk (with an offset
per channel's message index), which the mcap Writer keeps until then: about 2.8 KiB per chunk of
27 channels (measured), so a recorder's memory grows with the session, by chunk. Message indexes
stay: readers such as rosbags need them. Fewer, larger chunks are the lever.
"""

import time
from typing import Callable, Dict, Mapping, Optional, Sequence

from fes_recording.qos_metadata import profiles_to_yaml
from mcap.writer import CompressionType, Writer


PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
LIBRARY = 'fes_recording'
COMPRESSIONS = {'none': CompressionType.NONE, 'lz4': CompressionType.LZ4,
                'zstd': CompressionType.ZSTD}
# 256 KiB: the whole graph records about 600 KB/s, so chunks close by size about every 0.4 s
# and by age (0.5 s) otherwise; larger chunks mean fewer chunk indexes held (see Memory).
DEFAULT_CHUNK_SIZE_BYTES = 256 * 1024
# The mcap Writer must never close a chunk by itself: this writer decides when, and flushes.
_NEVER = 1 << 62


class BagWriter:
    """Write raw CDR messages of ROS 2 topics to an MCAP file, chunk by chunk."""

    def __init__(self, path: str, chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
                 chunk_interval_s: float = 0.5, compression: str = 'zstd',
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(f"compression '{compression}' is not one of {sorted(COMPRESSIONS)}")
        if chunk_size_bytes <= 0 or chunk_interval_s <= 0.0:
            raise ValueError('chunk_size_bytes and chunk_interval_s must be positive')
        self.path = path
        self._stream = open(path, 'wb')
        self._writer = Writer(self._stream, chunk_size=_NEVER,
                              compression=COMPRESSIONS[compression])
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._stream.flush()
        self._chunk_size_bytes = chunk_size_bytes
        self._chunk_interval_s = chunk_interval_s
        self._monotonic = monotonic
        self._schemas: Dict[str, int] = {}
        self._sequences: Dict[int, int] = {}
        self._pending_bytes = 0
        self._pending_messages = 0
        self._chunk_opened_s = 0.0
        self.messages_written = 0
        self.chunks_flushed = 0
        self.closed = False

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
                schema_id = self._writer.register_schema(
                    name=type_name, encoding=SCHEMA_ENCODING, data=schema_text.encode())
                self._schemas[type_name] = schema_id
        metadata = {'offered_qos_profiles': profiles_to_yaml(qos_profiles)}
        if type_hash:
            metadata['topic_type_hash'] = type_hash
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
            metadata=metadata)
        self._sequences[channel_id] = 0
        return channel_id

    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: Optional[int] = None) -> None:
        """Add one serialized message; close and flush the chunk once it is full."""
        sequence = self._sequences[channel_id] + 1
        self._sequences[channel_id] = sequence
        if self._pending_messages == 0:
            self._chunk_opened_s = self._monotonic()
        self._writer.add_message(
            channel_id=channel_id, log_time=log_time_ns, data=bytes(data),
            publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
            sequence=sequence)
        self.messages_written += 1
        self._pending_messages += 1
        self._pending_bytes += len(data)
        if self._pending_bytes >= self._chunk_size_bytes:
            self.flush()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record (name and string key/values) and flush it to the file."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._stream.flush()

    def maybe_flush(self) -> bool:
        """Flush the open chunk if it is older than ``chunk_interval_s``; return whether it did."""
        if self._pending_messages and (
                self._monotonic() - self._chunk_opened_s >= self._chunk_interval_s):
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and hand everything to the OS."""
        if self._pending_messages:
            self.chunks_flushed += 1
        self._writer.flush()
        self._pending_bytes = 0
        self._pending_messages = 0

    @property
    def pending_messages(self) -> int:
        """Messages in the open chunk, the most a crash can lose now."""
        return self._pending_messages

    def close(self) -> None:
        """Write the last chunk, the summary and the footer (a clean finish)."""
        if self.closed:
            return
        self.flush()
        self._writer.finish()
        self._stream.close()
        self.closed = True
