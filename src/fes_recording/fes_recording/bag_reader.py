"""
Read recorded MCAP files: raw or decoded messages, metadata, and recovery of a killed recording.

A recording cut short (SIGKILL, power loss) has no summary and may end inside a record.
``recover()`` reads it record by record, as far as its records are complete and their chunk
CRCs valid, and writes those records again as a complete, indexed MCAP.
"""

import contextlib
import dataclasses
import os
import tempfile
from typing import Dict, Iterable, Iterator, List, Optional, Tuple

from fes_recording.bag_writer import LIBRARY, PROFILE
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory


MAGIC = b'\x89MCAP0\r\n'


@dataclasses.dataclass
class RawMessage:
    """One recorded message, undecoded."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclasses.dataclass
class RecoveryReport:
    """What ``recover()`` found in a recording."""

    messages: int
    channels: int
    metadata: int
    complete: bool          # the source already had its footer (a clean finish)
    stop_reason: str        # why reading stopped ('' at a clean end)


def is_complete(path: str) -> bool:
    """Return whether the file ends with the MCAP footer magic (finished cleanly)."""
    with open(path, 'rb') as stream:
        stream.seek(0, 2)
        if stream.tell() < 2 * len(MAGIC):
            return False
        stream.seek(-len(MAGIC), 2)
        return stream.read() == MAGIC


def iter_raw(path: str, topics: Optional[Iterable[str]] = None) -> Iterator[RawMessage]:
    """Yield the messages of a complete MCAP in log-time order, undecoded."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(topics=topics):
            yield RawMessage(channel.topic, schema.name if schema else '', message.log_time,
                             message.publish_time, message.sequence, message.data)


def iter_decoded(path: str, topics: Optional[Iterable[str]] = None
                 ) -> Iterator[Tuple[str, int, object]]:
    """Yield (topic, log time ns, decoded message) with the mcap_ros2 decoder of each schema."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            yield channel.topic, message.log_time, decoded


def read_metadata(path: str) -> Dict[str, Dict[str, str]]:
    """Return every metadata record of a complete MCAP, by name."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        return {record.name: dict(record.metadata) for record in reader.iter_metadata()}


@dataclasses.dataclass
class TopicInfo:
    """A recorded channel: its type, schema and channel metadata."""

    type_name: str
    schema_encoding: str
    schema_text: Optional[str]      # None for a channel recorded without schema
    metadata: Dict[str, str]


def read_channels(path: str) -> Dict[str, TopicInfo]:
    """Return the channels of a complete MCAP by topic."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    if summary is None:
        raise ValueError(f'{path} has no summary (not finished; recover it first)')
    channels = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        channels[channel.topic] = TopicInfo(
            schema.name if schema else '', schema.encoding if schema else '',
            schema.data.decode() if schema else None, dict(channel.metadata))
    return channels


def _complete_records(path: str) -> Tuple[List[object], str]:
    """Read records in file order up to the first incomplete or corrupt one."""
    records: List[object] = []
    with open(path, 'rb') as stream:
        reader = StreamReader(stream, validate_crcs=True)
        try:
            for record in reader.records:
                records.append(record)
        except Exception as error:  # noqa: B902 - a cut record fails in struct, zstd, lz4 or mcap
            return records, f'{type(error).__name__}: {error}'
    return records, ''


def recover(source: str, destination: str) -> RecoveryReport:
    """
    Write the complete records of ``source`` (a possibly cut recording) as a finished MCAP.

    A chunk is read whole or not at all (its length and CRC are checked), so what is lost is
    what had not reached the file: at most the chunk being filled when the writer died.
    """
    complete = is_complete(source)
    records, stop_reason = _complete_records(source)
    schemas: Dict[int, int] = {}
    channels: Dict[int, int] = {}
    counts = {'messages': 0, 'metadata': 0}
    with open(destination, 'wb') as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        for record in records:
            if isinstance(record, Schema) and record.id not in schemas:
                schemas[record.id] = writer.register_schema(record.name, record.encoding,
                                                            record.data)
            elif isinstance(record, Channel) and record.id not in channels:
                channels[record.id] = writer.register_channel(
                    record.topic, record.message_encoding, schemas.get(record.schema_id, 0),
                    dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channels:
                writer.add_message(channels[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
                counts['messages'] += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                counts['metadata'] += 1
        writer.finish()
    return RecoveryReport(counts['messages'], len(channels), counts['metadata'], complete,
                          stop_reason)


@contextlib.contextmanager
def snapshot(path: str) -> Iterator[Optional[str]]:
    """
    Yield a finished copy of a recording in progress (None if it does not exist yet).

    The copy holds what the writer has flushed so far (its complete chunks), read with
    ``recover()``; it is deleted afterwards. For watching a live recording, and for tests.
    """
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
    """``python -m fes_recording.bag_reader SRC DST``: recover a cut recording."""
    import argparse
    parser = argparse.ArgumentParser(prog='python -m fes_recording.bag_reader',
                                     description=recover.__doc__)
    parser.add_argument('source', help='the recording (possibly cut by a crash)')
    parser.add_argument('destination', help='the finished MCAP to write')
    args = parser.parse_args(argv)
    report = recover(args.source, args.destination)
    state = 'finished cleanly' if report.complete else f'cut ({report.stop_reason})'
    print(f'{args.source}: {state}; wrote {args.destination}: {report.messages} messages on '
          f'{report.channels} channels, {report.metadata} metadata records')
    return 0


if __name__ == '__main__':
    import sys
    sys.exit(main())
