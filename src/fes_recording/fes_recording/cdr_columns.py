"""
Columns of chosen fields of many CDR messages of one type, decoded together with numpy.

The messages of a recorded topic nearly always share one layout: the same string lengths and
sequence lengths put every field at the same byte offset in each message. So the layout of one
message is found by walking its CDR once with the type's definition (the ros2msg schema the
recording embeds), and every message of the same length whose layout bytes are the same (the
length of each string and sequence, and the bytes of the strings asked for) is read at those
offsets from a 2-D byte array: one numpy slice per field for all of them, no Python per
message. Messages of another layout are walked one by one. CDR here is what ROS 2 publishes:
little-endian plain CDR behind a 4-byte encapsulation header, each primitive aligned to its
size (at most 8) from the end of that header; bytes after the last field are ignored (rclpy's
serialized messages can be longer than their content: the size is the typesupport's estimate).
"""

import dataclasses
import struct
from typing import Dict, List, Mapping, Sequence, Tuple

from fes_recording.schemas import definitions, Field, split_type_name
import numpy as np

ENCAPSULATION_SIZE = 4
LITTLE_ENDIAN_HEADERS = (b'\x00\x01', b'\x00\x03')     # CDR_LE, PL_CDR_LE
PRIMITIVES = {
    'bool': '?', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1',
    'int16': '<i2', 'uint16': '<u2', 'int32': '<i4', 'uint32': '<u4', 'float32': '<f4',
    'int64': '<i8', 'uint64': '<u8', 'float64': '<f8',
}
MAX_LAYOUTS = 8         # distinct layouts decoded in bulk; messages beyond are walked alone


class CdrError(ValueError):
    """A message that is not valid CDR of its type."""


@dataclasses.dataclass
class _Leaf:
    """Where one field asked for lies in one message."""

    offset: int
    kind: str                   # 'number', 'string' or 'strings'
    dtype: str = ''
    count: int = -1             # -1: a scalar; else the elements of an array or sequence
    text: object = None         # the value of a string field (str or tuple of str)


class _Walker:
    """Walk one message's CDR, noting the fields asked for and the bytes that fix the layout."""

    def __init__(self, types: Mapping[str, List[Field]], wanted: Sequence[str]) -> None:
        self.types = types
        self.wanted = set(wanted)

    def layout(self, data: bytes, type_name: str) -> Tuple[Dict[str, _Leaf], List[int]]:
        """Return the fields asked for and the layout bytes of one message."""
        if len(data) < ENCAPSULATION_SIZE or data[:2] not in LITTLE_ENDIAN_HEADERS:
            raise CdrError('not little-endian CDR')
        self.data = data
        self.leaves: Dict[str, _Leaf] = {}
        self.shape: List[int] = []          # byte offsets that fix the layout
        self._message(type_name, '', ENCAPSULATION_SIZE)
        return self.leaves, self.shape

    def _align(self, position: int, size: int) -> int:
        offset = position - ENCAPSULATION_SIZE
        return position + (-offset % size)

    def _u32(self, position: int) -> Tuple[int, int]:
        position = self._align(position, 4)
        if position + 4 > len(self.data):
            raise CdrError('message ends inside a length')
        self.shape.extend(range(position, position + 4))
        return struct.unpack_from('<I', self.data, position)[0], position + 4

    def _string(self, position: int, keep: bool) -> Tuple[str, int]:
        size, position = self._u32(position)
        if position + size > len(self.data) or size == 0 or self.data[position + size - 1]:
            raise CdrError('bad string (length, or no NUL at its end)')
        if keep:
            self.shape.extend(range(position, position + size))
        return self.data[position:position + size - 1].decode(), position + size

    def _message(self, type_name: str, path: str, position: int) -> int:
        if type_name not in self.types:
            raise CdrError(f'no definition of {type_name}')
        message_fields = self.types[type_name]
        if not message_fields:
            return position + 1             # an empty message is one uint8
        for field in message_fields:
            position = self._field(f'{path}{field.name}', field, position)
        return position

    def _field(self, path: str, field: Field, position: int) -> int:
        keep = path in self.wanted
        count = -1 if field.length is None else field.length
        if field.length == -1:
            count, position = self._u32(position)
        if field.type_name in PRIMITIVES or field.type_name in ('string', 'wstring'):
            return self._elements(path, field.type_name, count, position, keep)
        if keep:
            raise CdrError(f'{path} is a message, or holds messages: ask for its fields')
        if field.length is None:
            return self._message(field.type_name, path + '.', position)
        for index in range(count):
            position = self._message(field.type_name, f'{path}[{index}].', position)
        return position

    def _elements(self, path: str, primitive: str, count: int, position: int,
                  keep: bool) -> int:
        if primitive == 'string':
            texts = []
            for _ in range(1 if count < 0 else count):
                text, position = self._string(position, keep)
                texts.append(text)
            if keep:
                self.leaves[path] = _Leaf(0, 'strings' if count >= 0 else 'string',
                                          text=tuple(texts) if count >= 0 else texts[0])
            return position
        if primitive not in PRIMITIVES:
            raise CdrError(f'{path}: {primitive} is not supported')   # wstring
        dtype = PRIMITIVES[primitive]
        size = np.dtype(dtype).itemsize
        if count != 0:
            position = self._align(position, min(size, 8))
        end = position + size * max(count, 1) * (count != 0)
        if end > len(self.data):
            raise CdrError(f'message ends inside {path}')
        if keep:
            self.leaves[path] = _Leaf(position, 'number', dtype, count)
        return end


def _values(data: bytes, leaf: _Leaf) -> object:
    """Return one message's value of a field from its own layout."""
    if leaf.kind != 'number':
        return leaf.text
    values = np.frombuffer(data, leaf.dtype, max(leaf.count, 1), leaf.offset)
    return values[0] if leaf.count < 0 else values


def decode_columns(schema_text: str, type_name: str, messages: Sequence[bytes],
                   fields: Sequence[str]) -> Dict[str, object]:
    """
    Return the named fields of every message, as columns in message order.

    ``fields`` are dotted paths of primitive fields, arrays or sequences of primitives, strings
    or sequences of strings (``header.stamp.sec``, ``position``, ``name``). A numeric field
    gives a numpy array: shape (n,) for a scalar, (n, count) when every message has the same
    count, else a list of n arrays; a string field a list of n str, a string sequence a list
    of n tuples.
    """
    by_length: Dict[int, List[int]] = {}
    for number, message in enumerate(messages):
        by_length.setdefault(len(message), []).append(number)
    stacks = [(np.array(numbers), np.frombuffer(b''.join([messages[i] for i in numbers]),
                                                np.uint8).reshape(len(numbers), length))
              for length, numbers in by_length.items()]
    return decode_stacks(schema_text, type_name, len(messages), stacks, fields)


def decode_stacks(schema_text: str, type_name: str, count: int,
                  stacks: Sequence[Tuple[np.ndarray, np.ndarray]],
                  fields: Sequence[str]) -> Dict[str, object]:
    """
    Return the columns of ``count`` messages given as stacks of equal-length messages.

    A stack is (the messages' positions, a 2-D byte array of one message per row), as
    fes_recording.bag_reader.TopicBlock holds them. The columns are those of decode_columns.
    """
    package, name = split_type_name(type_name)
    top = f'{package}/{name}'
    walker = _Walker(definitions(schema_text, type_name), fields)
    rows: Dict[str, List[object]] = {f: [None] * count for f in fields}
    blocks: Dict[str, List[Tuple[np.ndarray, np.ndarray]]] = {f: [] for f in fields}
    layouts = 0
    single: List[Tuple[int, bytes]] = []
    for members_of, stack in stacks:
        pending = np.ones(len(members_of), bool)
        while pending.any() and layouts < MAX_LAYOUTS:
            layouts += 1
            first = int(np.flatnonzero(pending)[0])
            leaves, shape = walker.layout(stack[first].tobytes(), top)
            index = np.array(shape, dtype=np.intp)
            matching = pending & np.all(stack[:, index] == stack[first, index], axis=1)
            pending &= ~matching
            _take_block(leaves, fields, type_name, stack[matching], members_of[matching],
                        rows, blocks)
        single.extend((int(m), stack[i].tobytes()) for i, m in zip(
            np.flatnonzero(pending).tolist(), members_of[pending].tolist()))
    for member, data in single:             # layouts beyond MAX_LAYOUTS: one by one
        leaves, _ = walker.layout(data, top)
        for path in fields:
            rows[path][member] = _values(data, leaves[path])
    return {path: _assemble(rows[path], blocks[path], count) for path in fields}


def _take_block(leaves: Dict[str, _Leaf], fields: Sequence[str], type_name: str,
                block: np.ndarray, members: np.ndarray, rows: Dict[str, List[object]],
                blocks: Dict[str, List[Tuple[np.ndarray, np.ndarray]]]) -> None:
    """Read every field of the messages of one layout (the rows of ``block``)."""
    for path in fields:
        if path not in leaves:
            raise CdrError(f'{type_name} has no field {path}')
        leaf = leaves[path]
        if leaf.kind == 'number':
            size = np.dtype(leaf.dtype).itemsize * max(leaf.count, 1) * (leaf.count != 0)
            column = np.ascontiguousarray(block[:, leaf.offset:leaf.offset + size]).view(
                leaf.dtype)
            blocks[path].append((members, column if leaf.count >= 0 else column[:, 0]))
        else:
            for member in members.tolist():
                rows[path][member] = leaf.text


def _assemble(rows: List[object], blocks: List[Tuple[np.ndarray, np.ndarray]],
              count: int) -> object:
    """Join the bulk blocks and the single rows of one field into its column."""
    if not blocks:
        return rows
    shapes = {b.shape[1:] for _, b in blocks}
    single = [r for r in rows if r is not None]
    if len(shapes) == 1 and all(np.shape(r) == next(iter(shapes)) for r in single):
        column = np.empty((count,) + next(iter(shapes)), blocks[0][1].dtype)
        for members, block in blocks:
            column[members] = block
        for member, row in enumerate(rows):
            if row is not None:
                column[member] = row
        return column
    for members, block in blocks:
        for member, row in zip(members, block):
            rows[member] = row
    return rows
