"""The serial frame codec: layout, checksum, resynchronisation and corruption counting."""

import struct

from fes_sensors.boards import BOARDS
from fes_sensors.frame_codec import (crc16_ccitt, encode_frame, frame_length, FrameParser,
                                     HEADER_LEN, SYNC)
import pytest

GONIO = BOARDS['goniometer']
GYRO = BOARDS['gyro']


def test_crc_matches_the_published_check_value() -> None:
    # CRC-16/CCITT-FALSE catalogue check value (reveng.sourceforge.io CRC catalogue).
    assert crc16_ccitt(b'123456789') == 0x29B1


def test_frame_layout_is_the_documented_one() -> None:
    frame = encode_frame(GONIO.board_id, 0x01020304, [0, 1, 65535])
    assert frame[:2] == b'\xa5\x5a'
    assert frame[2] == GONIO.board_id
    assert frame[3:7] == bytes([4, 3, 2, 1])            # sequence, little-endian
    assert frame[7] == 3                                 # channel count
    assert frame[8:14] == bytes([0, 0, 1, 0, 0xFF, 0xFF])
    assert len(frame) == frame_length(3) == 2 + 1 + 4 + 1 + 6 + 2
    (crc,) = struct.unpack('<H', frame[-2:])
    assert crc == crc16_ccitt(frame[2:-2])


def test_round_trip_keeps_signed_gyro_counts() -> None:
    counts = list(range(-32768, 32768, 3277))[:21]
    parser = FrameParser()
    frames = parser.feed(encode_frame(GYRO.board_id, 7, counts))
    assert [(f.board_id, f.sequence, list(f.counts)) for f in frames] == [
        (GYRO.board_id, 7, counts)]


def test_encoder_refuses_what_the_word_cannot_carry() -> None:
    with pytest.raises(ValueError):
        encode_frame(GONIO.board_id, 0, [65536])
    with pytest.raises(ValueError):
        encode_frame(GYRO.board_id, 0, [-32769])
    with pytest.raises(ValueError):
        encode_frame(99, 0, [1])


def test_byte_by_byte_feeding_gives_every_frame() -> None:
    stream = b''.join(encode_frame(GONIO.board_id, k, [k, 2 * k]) for k in range(5))
    parser = FrameParser()
    frames = []
    for byte in stream:
        frames += parser.feed(bytes([byte]))
    assert [f.sequence for f in frames] == [0, 1, 2, 3, 4]
    assert parser.frames_corrupted == 0 and parser.bytes_discarded == 0


def test_parser_resynchronises_after_garbage_with_false_sync() -> None:
    good = [encode_frame(GONIO.board_id, k, [100 + k] * 6) for k in range(4)]
    garbage = b'\x00' + SYNC + b'\x01\xff' + SYNC   # false sync pairs inside the noise
    parser = FrameParser()
    frames = parser.feed(good[0] + garbage + good[1] + good[2] + garbage + good[3])
    assert [f.sequence for f in frames] == [0, 1, 2, 3]
    assert parser.frames_corrupted == 2       # two runs of bad bytes between valid frames
    assert parser.bytes_discarded == 2 * len(garbage)


def test_a_flipped_byte_costs_exactly_its_frame() -> None:
    frames = [bytearray(encode_frame(GONIO.board_id, k, [1000 * k] * 6)) for k in range(6)]
    frames[2][HEADER_LEN + 3] ^= 0x40
    frames[4][HEADER_LEN] ^= 0x01
    parser = FrameParser()
    decoded = parser.feed(b''.join(bytes(f) for f in frames))
    assert [f.sequence for f in decoded] == [0, 1, 3, 5]
    assert parser.frames_corrupted == 2


def test_bytes_before_the_first_frame_are_not_corruption() -> None:
    # A port opened in the middle of a frame: its tail is discarded silently.
    frame = encode_frame(GONIO.board_id, 9, [5] * 6)
    parser = FrameParser()
    decoded = parser.feed(frame[5:] + frame)
    assert [f.sequence for f in decoded] == [9]
    assert parser.frames_corrupted == 0 and parser.bytes_discarded == len(frame) - 5


def test_truncated_frame_followed_by_a_good_one() -> None:
    first = encode_frame(GONIO.board_id, 1, [7] * 6)
    second = encode_frame(GONIO.board_id, 2, [8] * 6)
    third = encode_frame(GONIO.board_id, 3, [9] * 6)
    parser = FrameParser()
    decoded = parser.feed(first + second[:9] + third)
    assert [f.sequence for f in decoded] == [1, 3]
    assert parser.frames_corrupted == 1
