"""
The acquisition boards' serial frame: encoder and a resynchronising stream parser.

Frame layout (all multi-byte fields little-endian), documented in the package README::

    0xA5 0x5A | board u8 | sequence u32 | n u8 | n x count (u16, or i16 on signed boards)
    | crc u16

The CRC is CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection, no final
XOR) over every byte from the board id to the last count, so neither sync byte is covered.
"""

from dataclasses import dataclass
import struct
from typing import List, Sequence, Tuple

from fes_sensors.boards import BOARDS_BY_ID, BoardSpec

SYNC = b'\xa5\x5a'
HEADER = struct.Struct('<BIB')          # board id, sequence, channel count
HEADER_LEN = len(SYNC) + HEADER.size    # bytes before the first count
CRC_LEN = 2
MAX_CHANNELS = 32                       # the largest board (gyroscope) has 21
SEQUENCE_MODULO = 2 ** 32


def _crc_table() -> Tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16_ccitt(data: bytes) -> int:
    """Return the CRC-16/CCITT-FALSE of ``data`` (check value of b'123456789' is 0x29B1)."""
    crc = 0xFFFF
    for byte in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]
    return crc


def frame_length(channels: int) -> int:
    """Return the length in bytes of a frame with ``channels`` counts."""
    return HEADER_LEN + 2 * channels + CRC_LEN


def _count_format(spec: BoardSpec, channels: int) -> str:
    return '<' + ('h' if spec.signed else 'H') * channels


def encode_frame(board_id: int, sequence: int, counts: Sequence[int]) -> bytes:
    """
    Encode one frame.

    Raises ValueError for an unknown board, a channel count outside 1..MAX_CHANNELS, or a count
    that its 16-bit word cannot carry (the caller decides whether to saturate).
    """
    spec = BOARDS_BY_ID.get(board_id)
    if spec is None:
        raise ValueError(f'unknown board id {board_id}')
    if not 1 <= len(counts) <= MAX_CHANNELS:
        raise ValueError(f'{len(counts)} channels, expected 1..{MAX_CHANNELS}')
    try:
        payload = HEADER.pack(board_id, sequence % SEQUENCE_MODULO, len(counts))
        payload += struct.pack(_count_format(spec, len(counts)), *(int(c) for c in counts))
    except struct.error as error:
        raise ValueError(f'count does not fit the {spec.name} board word: {error}') from None
    return SYNC + payload + struct.pack('<H', crc16_ccitt(payload))


@dataclass(frozen=True)
class DecodedFrame:
    """One valid frame taken from the byte stream."""

    board_id: int
    sequence: int
    counts: Tuple[int, ...]


class FrameParser:
    """
    Cut a byte stream into valid frames, whatever garbage or corruption it carries.

    After a bad header or checksum the parser drops one byte and searches for the next sync
    pair, so one corrupted frame costs at most that frame. ``frames_corrupted`` counts runs of
    invalid bytes between two valid frames (a frame that fails its checksum, a bad header,
    bytes before a sync); bytes before the first valid frame after ``reset()`` (a port opened
    in the middle of a frame) are discarded without counting.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.frames_corrupted = 0
        self.bytes_discarded = 0
        self._synced = False
        self._in_bad_run = False

    def reset(self) -> None:
        """Forget buffered bytes, e.g. after the port was reopened."""
        self._buffer.clear()
        self._synced = False
        self._in_bad_run = False

    def _discard(self, count: int) -> None:
        del self._buffer[:count]
        self.bytes_discarded += count
        if self._synced and not self._in_bad_run:
            self.frames_corrupted += 1
        self._in_bad_run = True

    def feed(self, data: bytes) -> List[DecodedFrame]:
        """Add received bytes; return the frames they complete, in order."""
        self._buffer += data
        frames: List[DecodedFrame] = []
        buffer = self._buffer
        while True:
            start = buffer.find(SYNC)
            if start < 0:
                # Keep a trailing first sync byte: its partner may be in the next read.
                keep = 1 if buffer[-1:] == SYNC[:1] else 0
                if len(buffer) > keep:
                    self._discard(len(buffer) - keep)
                return frames
            if start > 0:
                self._discard(start)
            if len(buffer) < HEADER_LEN:
                return frames
            board_id, sequence, channels = HEADER.unpack_from(buffer, len(SYNC))
            spec = BOARDS_BY_ID.get(board_id)
            if spec is None or not 1 <= channels <= MAX_CHANNELS:
                self._discard(1)
                continue
            total = frame_length(channels)
            if len(buffer) < total:
                return frames
            (crc,) = struct.unpack_from('<H', buffer, total - CRC_LEN)
            if crc16_ccitt(bytes(buffer[len(SYNC):total - CRC_LEN])) != crc:
                self._discard(1)
                continue
            counts = struct.unpack_from(_count_format(spec, channels), buffer, HEADER_LEN)
            frames.append(DecodedFrame(board_id, sequence, counts))
            del buffer[:total]
            self._synced = True
            self._in_bad_run = False
