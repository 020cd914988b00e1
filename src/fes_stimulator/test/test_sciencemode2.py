"""ScienceMode2 codec: the test vectors of docs/protocols.md, stuffing, CRC, resynchronising."""

import random

from fes_stimulator import sciencemode2 as sm2
import pytest

# docs/protocols.md, "ScienceMode2", test vectors: (name, encoder, hex, number, command, data)
VECTORS = [
    ('InitAck', lambda: sm2.encode_init_ack(0, 0), 'f0 81 7f 81 56 00 02 00 0f', 0, 2, '00'),
    ('GetStimulationMode', lambda: sm2.encode_get_stimulation_mode(1),
     'f0 81 76 81 57 01 0a 0f', 1, 10, ''),
    ('Watchdog', lambda: sm2.encode_watchdog(4), 'f0 81 1d 81 57 04 04 0f', 4, 4, ''),
    ('InitChannelListMode', lambda: sm2.encode_init_channel_list_mode(2, 0, 0x03, 0, 13, 38),
     'f0 81 37 81 5c 02 1e 00 03 00 0d 00 26 00 0f', 2, 30, '00 03 00 0d 00 26 00'),
    ('StartChannelListMode',
     lambda: sm2.encode_start_channel_list_mode(3, [(0, 300, 40), (0, 240, 15)]),
     'f0 81 5e 81 59 03 20 00 01 2c 28 00 00 81 a5 81 5a 0f', 3, 32, '00 01 2c 28 00 00 f0 0f'),
    ('StopChannelListMode', lambda: sm2.encode_stop_channel_list_mode(5),
     'f0 81 fa 81 57 05 22 0f', 5, 34, ''),
    ('SinglePulse', lambda: sm2.encode_single_pulse(6, 0, 200, 20),
     'f0 81 61 81 53 06 24 00 00 c8 14 0f', 6, 36, '00 00 c8 14'),
    ('device Init', lambda: sm2.encode_init(0, 1), 'f0 81 47 81 56 00 01 01 0f', 0, 1, '01'),
    ('InitChannelListModeAck', lambda: sm2.encode_ack(2, sm2.INIT_CHANNEL_LIST_MODE_ACK, 0),
     'f0 81 17 81 56 02 1f 00 0f', 2, 31, '00'),
]
IDS = [v[0] for v in VECTORS]


@pytest.mark.parametrize('name, encode, expected, number, command, data', VECTORS, ids=IDS)
def test_vectors_encode(name, encode, expected, number, command, data) -> None:
    assert encode() == bytes.fromhex(expected)


@pytest.mark.parametrize('name, encode, expected, number, command, data', VECTORS, ids=IDS)
def test_vectors_decode(name, encode, expected, number, command, data) -> None:
    parser = sm2.PacketParser()
    (packet,) = parser.feed(bytes.fromhex(expected))
    assert packet == sm2.Packet(number, command, bytes.fromhex(data))
    assert parser.garbage_bytes == parser.crc_errors == parser.framing_errors == 0


def test_all_vectors_in_one_stream_byte_by_byte() -> None:
    parser = sm2.PacketParser()
    stream = b''.join(bytes.fromhex(v[2]) for v in VECTORS)
    packets = [p for byte in stream for p in parser.feed(bytes([byte]))]
    assert [(p.number, p.command) for p in packets] == [(v[3], v[4]) for v in VECTORS]


def test_crc8_check_value() -> None:
    # The standard check value of CRC-8 (poly 0x07, init 0, no reflection): "123456789" -> 0xF4.
    assert sm2.crc8(b'123456789') == 0xF4 == sm2.crc8_bitwise(b'123456789')
    rng = random.Random(7)
    for _ in range(200):
        data = bytes(rng.randrange(256) for _ in range(rng.randint(0, 70)))
        assert sm2.crc8(data) == sm2.crc8_bitwise(data)


def test_stuffed_crc_and_len_may_be_framing_bytes() -> None:
    # Search packets whose CRC is 0x0F or 0xF0: the parser must take the byte after 81 literally.
    found = set()
    for number in range(256):
        packet = sm2.encode_watchdog(number)
        crc = packet[2] ^ sm2.STUFF_KEY
        if crc in (sm2.START, sm2.STOP, sm2.STUFF):
            (decoded,) = sm2.PacketParser().feed(packet)
            assert decoded == sm2.Packet(number, sm2.WATCHDOG, b'')
            found.add(crc)
    assert found  # at least one such packet was exercised


def random_packet(rng: random.Random) -> sm2.Packet:
    # Bias the data towards the framing bytes to exercise the stuffing.
    pool = [0xF0, 0x0F, 0x81, 0x55, 0x00, 0xFF]
    data = bytes(rng.choice(pool) if rng.random() < 0.3 else rng.randrange(256)
                 for _ in range(rng.randint(0, sm2.MAX_DATA)))
    return sm2.Packet(rng.randrange(256), rng.choice(pool + [rng.randrange(256)]), data)


def test_round_trip_random_packets() -> None:
    rng = random.Random(4)
    for _ in range(3000):
        packet = random_packet(rng)
        encoded = sm2.encode_packet(packet.number, packet.command, packet.data)
        body = encoded[5:-1]
        assert sm2.START not in body and sm2.STOP not in body
        assert sm2.PacketParser().feed(encoded) == [packet]


def is_subsequence(wanted: list, found: list) -> bool:
    iterator = iter(found)
    return all(any(w == f for f in iterator) for w in wanted)


def test_garbage_between_packets_loses_nothing_valid() -> None:
    rng = random.Random(5)
    for trial in range(1000):
        parser = sm2.PacketParser()
        stream = bytearray()
        wanted = []
        for _ in range(rng.randint(1, 6)):
            # Garbage rich in framing bytes, including truncated packets.
            garbage = bytearray(rng.choice([0xF0, 0x0F, 0x81, rng.randrange(256)])
                                for _ in range(rng.randint(0, 20)))
            if rng.random() < 0.3:
                garbage += sm2.encode_watchdog(rng.randrange(256))[:rng.randint(1, 7)]
            stream += garbage
            packet = random_packet(rng)
            stream += sm2.encode_packet(packet.number, packet.command, packet.data)
            wanted.append(packet)
        found = []
        index = 0
        while index < len(stream):
            size = rng.randint(1, 40)
            found += [p for p in parser.feed(bytes(stream[index:index + size])) if not p.error]
            index += size
        assert is_subsequence(wanted, found), trial


def test_pure_random_bytes_never_crash() -> None:
    rng = random.Random(6)
    parser = sm2.PacketParser()
    for _ in range(200):
        parser.feed(bytes(rng.randrange(256) for _ in range(rng.randint(0, 300))))
    counted = parser.garbage_bytes + parser.framing_errors + parser.crc_errors
    assert counted > 0


def test_corrupted_byte_is_a_crc_error() -> None:
    packet = bytearray(sm2.encode_single_pulse(6, 0, 200, 20))
    packet[-2] ^= 0x01  # current 20 -> 21
    parser = sm2.PacketParser()
    (decoded,) = parser.feed(bytes(packet))
    assert decoded.error.startswith('CRC') and parser.crc_errors == 1
    assert (decoded.number, decoded.command) == (6, sm2.SINGLE_PULSE)


def test_wrong_length_is_reported() -> None:
    packet = bytearray(sm2.encode_watchdog(4))
    packet[4] = 3 ^ sm2.STUFF_KEY  # LEN 3 instead of 2
    (decoded,) = sm2.PacketParser().feed(bytes(packet))
    assert decoded.error.startswith('LEN')


def test_second_start_drops_the_partial_packet() -> None:
    parser = sm2.PacketParser()
    stream = bytes.fromhex('f0 81 61 81 53 06 24') + sm2.encode_watchdog(4)
    assert parser.feed(stream) == [sm2.Packet(4, sm2.WATCHDOG, b'')]
    assert parser.framing_errors == 1


def test_signed_results() -> None:
    ack = sm2.encode_ack(9, sm2.START_CHANNEL_LIST_MODE_ACK, sm2.RESULT_WRONG_MODE)
    (packet,) = sm2.PacketParser().feed(ack)
    assert sm2.to_signed(packet.data[0]) == -3 and packet.data == b'\xfd'


@pytest.mark.parametrize('call, message', [
    (lambda: sm2.encode_init_channel_list_mode(0, 0, 3, 0, 12, 38), 'firmware minimum'),
    (lambda: sm2.encode_init_channel_list_mode(0, 0, 3, 0, 13, 2049), 't1 code'),
    # t1 >= pulses_per_group * t2: 3 x 8 ms = 24 ms > t1 = 20 ms
    (lambda: sm2.encode_init_channel_list_mode(0, 0, 3, 0, 13, 38, 3), 't1'),
    (lambda: sm2.encode_init_channel_list_mode(0, 8, 3, 0, 13, 38), 'low-frequency factor'),
    (lambda: sm2.encode_init_channel_list_mode(0, 0, 3, 4, 13, 38), 'subset'),
    (lambda: sm2.encode_init_channel_list_mode(0, 0, 0, 0, 13, 38), 'selects no channel'),
    (lambda: sm2.encode_start_channel_list_mode(0, [(0, 501, 10)]), 'pulse width'),
    (lambda: sm2.encode_start_channel_list_mode(0, [(0, 100, 131)]), 'current'),
    (lambda: sm2.encode_start_channel_list_mode(0, [(3, 100, 10)]), 'mode'),
    (lambda: sm2.encode_start_channel_list_mode(0, [(0, 1, 1)] * 9), 'channels'),
    (lambda: sm2.encode_single_pulse(0, 8, 100, 10), 'channel index'),
    (lambda: sm2.encode_packet(0, 1, bytes(61)), 'exceeds'),
])
def test_parameter_errors(call, message: str) -> None:
    with pytest.raises(sm2.ScienceMode2Error, match=message):
        call()


def test_timing_codes() -> None:
    assert sm2.t2_ms(13) == 8.0 and sm2.t1_ms(38) == 20.0
    assert sm2.t1_code_for_period(50.0) == 98


def test_fast_frame_scan_agrees_with_the_bytewise_scan() -> None:
    # Frames cut anywhere, around the longest frame, with stray start, stop and escape bytes:
    # the C-speed path of _scan and the byte loop must give the same answer every time.
    rng = random.Random(7)
    special = [sm2.START, sm2.STOP, sm2.STUFF, 0xA5, 0x5A, 0xD4, 0x00]
    plain = 0
    for _ in range(20000):
        length = rng.choice([rng.randrange(0, 40),
                             rng.randrange(sm2.MAX_FRAME - 8, sm2.MAX_FRAME + 4)])
        body = bytes(rng.choice(special) if rng.random() < 0.02 else rng.randrange(256)
                     for _ in range(length))
        parser = sm2.PacketParser()
        parser._buffer = bytearray([sm2.START, sm2.STUFF, rng.randrange(256), sm2.STUFF,
                                    rng.randrange(256)]) + body
        assert parser._scan() == parser._scan_bytewise(), parser._buffer.hex()
        plain += sm2.STUFF not in body
    assert 2000 < plain < 18000   # both paths were exercised
