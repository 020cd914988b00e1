"""
A session's recording: one MCAP file, or a rosbag2 bag directory split by duration or size.

Without a split bound the recording is ``<output_dir>/<name>.mcap``. With one (rosbag2's
``max_bag_duration``, seconds, and ``max_bag_size``, bytes; 0 = no bound) it is a bag
directory as ``ros2 bag record`` writes it: ``<output_dir>/<name>/<name>_0.mcap``,
``<name>_1.mcap``, ... and, once finished, ``metadata.yaml``. A file is closed, and the next
begun, before the first message that would make it longer than the duration bound (from its
first message's log time) or when it already holds the size bound. Each file is a complete
MCAP with every topic and every metadata record written so far, and its ``rosbag2`` record
describes the bag up to that file, as rosbag2 does. Closing a file drops what its writer kept
for the summary, so a split recording's memory stays bounded however long the session.
"""

import os
import pathlib
import time
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from fes_recording import rosbag2_metadata
from fes_recording.bag_writer import BagWriter, DEFAULT_CHUNK_SIZE_BYTES
from fes_recording.session_info import session_path

NS_PER_S = 1_000_000_000
# rosbag2 refuses smaller size bounds for MCAP (its storage plugin's minimum split size).
MIN_SPLIT_SIZE_BYTES = 1024


class RecordingWriter:
    """Write a session to one MCAP file, or to a bag directory of files split by bounds."""

    def __init__(self, output_dir: str, name: str, max_bag_duration_s: float = 0.0,
                 max_bag_size: int = 0, chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
                 chunk_interval_s: float = 0.5, compression: str = 'zstd',
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        if max_bag_duration_s < 0.0 or max_bag_size < 0:
            raise ValueError('split bounds must not be negative (0: no bound)')
        if 0 < max_bag_size < MIN_SPLIT_SIZE_BYTES:
            raise ValueError(f'max_bag_size must be 0 or at least {MIN_SPLIT_SIZE_BYTES} bytes')
        self._max_duration_ns = int(round(max_bag_duration_s * NS_PER_S))
        self._max_size = max_bag_size
        self.split = bool(self._max_duration_ns or self._max_size)
        self._options = (chunk_size_bytes, chunk_interval_s, compression, monotonic)
        if self.split:
            self.path = session_path(output_dir, name, directory=True)
            self.path.mkdir(parents=True)
        else:
            self.path = session_path(output_dir, name)
        self._topics: List[Tuple[str, str, Optional[str], List[Mapping[str, object]], str]] = []
        self._metadata: Dict[str, Dict[str, str]] = {}
        self._sequences: List[int] = []
        self._earlier_files: List[rosbag2_metadata.FileSpan] = []
        self._earlier_counts: List[int] = []
        self.files: List[str] = []
        self.messages_written = 0
        self._earlier_chunks = 0
        self.closed = False
        self._open_file()

    def _open_file(self) -> None:
        if self.split:
            path = self.path / f'{self.path.name}_{len(self.files)}.mcap'
        else:
            path = self.path
        self.files.append(str(path))
        self._writer = BagWriter(str(path), *self._options)
        self._ids = [self._writer.add_channel(*topic) for topic in self._topics]
        for name, data in self._metadata.items():
            self._writer.add_metadata(name, data)
        self._file_first_ns: Optional[int] = None

    @property
    def current_file(self) -> str:
        """Return the file being written."""
        return self.files[-1]

    def add_channel(self, topic: str, type_name: str, schema_text: Optional[str],
                    qos_profiles: Sequence[Mapping[str, object]], type_hash: str = '') -> int:
        """Register a topic (see BagWriter.add_channel); return its id in this recording."""
        entry = (topic, type_name, schema_text, [dict(p) for p in qos_profiles], type_hash)
        self._topics.append(entry)
        self._sequences.append(0)
        self._earlier_counts.append(0)
        self._ids.append(self._writer.add_channel(*entry))
        return len(self._topics) - 1

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record now, and into every later file too."""
        self._metadata[name] = {str(k): str(v) for k, v in data.items()}
        self._writer.add_metadata(name, self._metadata[name])

    def write(self, topic_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: Optional[int] = None) -> None:
        """Add one serialized message, starting the next file first if a bound says so."""
        if self.split and self._file_first_ns is not None and (
                (self._max_size and self._writer.size_bytes >= self._max_size)
                or (self._max_duration_ns
                    and log_time_ns - self._file_first_ns > self._max_duration_ns)):
            self._next_file()
        if self._file_first_ns is None:
            self._file_first_ns = log_time_ns
        self._sequences[topic_id] += 1
        self._writer.write(self._ids[topic_id], log_time_ns, data, publish_time_ns,
                           self._sequences[topic_id])
        self.messages_written += 1

    def _bag_metadata(self) -> Dict[str, object]:
        """Return the rosbag2 BagMetadata of every file so far, the current one last."""
        files = self._earlier_files + [self._writer.file_span(self._relative(self.current_file))]
        counts = self._writer.topic_counts()
        for count, earlier in zip(counts, self._earlier_counts):
            count.message_count += earlier
        return rosbag2_metadata.bag_metadata(files, counts)

    def _relative(self, path: str) -> str:
        return os.path.basename(path)

    def _next_file(self) -> None:
        self._writer.flush()
        metadata = self._bag_metadata()
        self._earlier_files.append(self._writer.file_span(self._relative(self.current_file)))
        for number, count in enumerate(self._writer.topic_counts()):
            self._earlier_counts[number] += count.message_count
        self._earlier_chunks += self._writer.chunks_flushed
        self._writer.close(metadata)
        self._open_file()

    def maybe_flush(self) -> bool:
        """Write the open chunks if the oldest is old enough (BagWriter.maybe_flush)."""
        return self._writer.maybe_flush()

    def flush(self) -> None:
        """Write every open chunk now."""
        self._writer.flush()

    @property
    def pending_messages(self) -> int:
        """Messages not yet in a file, the most a crash can lose now."""
        return self._writer.pending_messages

    @property
    def chunks_flushed(self) -> int:
        """Chunks written so far, in every file."""
        return self._earlier_chunks + self._writer.chunks_flushed

    def close(self) -> None:
        """Finish the last file; a bag directory also gets its metadata.yaml."""
        if self.closed:
            return
        self._writer.flush()
        metadata = self._bag_metadata()
        self._writer.close(metadata)
        if self.split:
            (pathlib.Path(self.path) / rosbag2_metadata.METADATA_FILE).write_text(
                rosbag2_metadata.metadata_file_text(metadata))
        self.closed = True
