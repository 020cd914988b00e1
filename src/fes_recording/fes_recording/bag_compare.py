"""
Compare two recordings message by message (are two runs of the same session the same?).

For each topic, the messages stamped (``header.stamp``) at or after ``--from-s`` are compared
in recorded order, field by field as decoded from their schema (stamps included, so "the same"
means the same content at the same simulated times; floats by their bits, so -0.0 is not 0.0).
Not the serialized bytes: the middleware leaves CDR alignment padding uninitialised, so two
equal messages can differ there. Log times are not compared: a recorder stamps them from the
wall clock. Exit status 0 when every topic is identical, 1 when one differs, 2 when a file
cannot be read.

    python -m fes_recording.bag_compare A.mcap B.mcap [--topics /stim/command /phase ...]
"""

import argparse
import struct
import sys
import types
from typing import Callable, Dict, List, NamedTuple, Optional, Sequence

from fes_recording.bag_reader import BagError, decoders, RawMessage, Recording

# The loop's messages: what a repeatable lockstep session must repeat.
DEFAULT_TOPICS = ('/stim/command', '/phase', '/plant/truth/joint_states')
# Serialized CDR: a 4-byte encapsulation header, then (every message here begins with a
# std_msgs/Header) the stamp's int32 seconds and uint32 nanoseconds.
STAMP = struct.Struct('<iI')
STAMP_OFFSET = 4
CDR_LITTLE_ENDIAN = b'\x00\x01'


class TopicComparison(NamedTuple):
    """One topic of two recordings, from the same stamp on."""

    topic: str
    count_a: int
    count_b: int
    first_difference: Optional[int]    # index of the first differing message, None if none
    stamp_a_s: Optional[float]         # the stamps at that index (None past a recording's end)
    stamp_b_s: Optional[float]

    @property
    def identical(self) -> bool:
        return self.first_difference is None and self.count_a == self.count_b


def header_stamp_s(message: RawMessage) -> float:
    """Return the ``header.stamp`` of a serialized message that begins with a Header, s."""
    if message.data[:2] != CDR_LITTLE_ENDIAN or len(message.data) < STAMP_OFFSET + STAMP.size:
        raise BagError(f'{message.topic}: not a little-endian CDR message with a header')
    sec, nanosec = STAMP.unpack_from(message.data, STAMP_OFFSET)
    return sec + nanosec * 1e-9


def stamped_from(messages: List[RawMessage], from_s: float) -> List[RawMessage]:
    """Return the messages stamped at or after ``from_s``, in recorded order."""
    return [m for m in messages if header_stamp_s(m) >= from_s - 1e-9]


def content(value: object) -> object:
    """Return a decoded message as nested tuples that are equal exactly when the fields are."""
    if isinstance(value, types.SimpleNamespace):
        return tuple((name, content(getattr(value, name))) for name in value.__slots__)
    if isinstance(value, (list, tuple)):
        return tuple(content(item) for item in value)
    if isinstance(value, float):
        return struct.pack('<d', value)
    return value


Decode = Callable[[bytes], object]


def compare_topic(topic: str, a: List[RawMessage], b: List[RawMessage], decode_a: Decode,
                  decode_b: Decode) -> TopicComparison:
    """Compare two message lists of one topic by their decoded content."""
    for index, (left, right) in enumerate(zip(a, b)):
        if left.data != right.data and content(decode_a(left.data)) != content(
                decode_b(right.data)):
            return TopicComparison(topic, len(a), len(b), index, header_stamp_s(left),
                                   header_stamp_s(right))
    if len(a) != len(b):
        index = min(len(a), len(b))
        return TopicComparison(
            topic, len(a), len(b), index,
            header_stamp_s(a[index]) if index < len(a) else None,
            header_stamp_s(b[index]) if index < len(b) else None)
    return TopicComparison(topic, len(a), len(b), None, None, None)


def compare(path_a: str, path_b: str, topics: Sequence[str] = DEFAULT_TOPICS,
            from_s: float = 0.0, until_s: Optional[float] = None) -> List[TopicComparison]:
    """
    Compare ``topics`` of two recordings from stamp ``from_s`` on (up to ``until_s``).

    Without ``until_s`` each topic is compared up to the earlier of its last stamps in the two
    recordings, so a recorder that stopped a little later in one run (a topic's last message
    recorded in one and not the other) is no difference.
    """
    with Recording(path_a) as first, Recording(path_b) as second:
        found_a, found_b = first.topics(list(topics)), second.topics(list(topics))
        decode_a, decode_b = decoders(first), decoders(second)
    runs: List[Dict[str, List[RawMessage]]] = [
        {topic: stamped_from(found.get(topic, []), from_s) for topic in topics}
        for found in (found_a, found_b)]
    comparisons = []
    for topic in topics:
        end_s = until_s
        if end_s is None:
            end_s = min(max((header_stamp_s(m) for m in run[topic]), default=from_s)
                        for run in runs)
        missing = [path for path, found, decode in ((path_a, found_a, decode_a),
                                                    (path_b, found_b, decode_b))
                   if found.get(topic) and topic not in decode]
        if missing:
            raise BagError(f'{missing[0]}: {topic} was recorded without a schema')
        comparisons.append(compare_topic(
            topic, [m for m in runs[0][topic] if header_stamp_s(m) <= end_s + 1e-9],
            [m for m in runs[1][topic] if header_stamp_s(m) <= end_s + 1e-9],
            decode_a.get(topic), decode_b.get(topic)))
    return comparisons


def describe(comparisons: List[TopicComparison]) -> str:
    """Return one line per topic."""
    lines = []
    for c in comparisons:
        if c.identical:
            lines.append(f'{c.topic}: identical, {c.count_a} messages')
            continue

        def at(stamp: Optional[float]) -> str:
            return 'its end' if stamp is None else f't = {stamp:.3f} s'
        lines.append(f'{c.topic}: DIFFERENT from message {c.first_difference} '
                     f'({at(c.stamp_a_s)} in the first, {at(c.stamp_b_s)} in the second); '
                     f'{c.count_a} and {c.count_b} messages')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m fes_recording.bag_compare',
        description='Compare two recordings message by message (header stamps and content).')
    parser.add_argument('first')
    parser.add_argument('second')
    parser.add_argument('--topics', nargs='+', default=list(DEFAULT_TOPICS))
    parser.add_argument('--from-s', type=float, default=0.0,
                        help='compare messages stamped at or after this time, s')
    parser.add_argument('--until-s', type=float, default=None,
                        help='and up to this one (default: the earlier recording end)')
    args = parser.parse_args(argv)
    try:
        comparisons = compare(args.first, args.second, args.topics, args.from_s, args.until_s)
    except BagError as error:
        print(f'bag_compare: {error}', file=sys.stderr)
        return 2
    print(describe(comparisons))
    return 0 if all(c.identical for c in comparisons) else 1


if __name__ == '__main__':
    sys.exit(main())
