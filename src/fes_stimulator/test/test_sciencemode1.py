"""ScienceMode1 codec: the test vectors of docs/protocols.md, round trips, garbage, limits."""

import random

from fes_stimulator import sciencemode1 as sm1
import pytest

# docs/protocols.md, "ScienceMode1", test vectors.
VECTORS = [
    ('single pulse ch3 200 us 120 mA', lambda: sm1.encode_single_pulse(2, 200, 120),
     'E2 21 48 78'),
    ('single pulse ch6 221 us 55 mA', lambda: sm1.encode_single_pulse(5, 221, 55),
     'F9 51 5D 37'),
    ('init', lambda: sm1.encode_init(1, 0x13, 0x10, 7, 98), '94 44 62 00 70 62'),
    ('stop', sm1.encode_stop, 'C0'),
]


@pytest.mark.parametrize('name, encode, expected', VECTORS, ids=[v[0] for v in VECTORS])
def test_vectors_encode(name: str, encode, expected: str) -> None:
    assert encode() == bytes.fromhex(expected)


def test_vectors_decode() -> None:
    parser = sm1.CommandParser()
    commands = parser.feed(bytes.fromhex('E2 21 48 78 F9 51 5D 37 94 44 62 00 70 62 C0'))
    assert [(c.ident, c.checksum_ok, c.fields) for c in commands] == [
        (sm1.IDENT_SINGLE_PULSE, True, (2, 200, 120)),
        (sm1.IDENT_SINGLE_PULSE, True, (5, 221, 55)),
        (sm1.IDENT_INIT, True, (1, 0x13, 0x10, 7, 98)),
        (sm1.IDENT_STOP, True, ()),
    ]


def test_init_timing_of_vector() -> None:
    # Main_Time 98 -> 50 ms, Group_Time 7 -> 5 ms (the description's worked example).
    assert sm1.main_period_ms(98) == 50.0
    assert sm1.group_time_ms(7) == 5.0


def test_update_fields_are_three_bytes_per_channel() -> None:
    # mode 1, width 500 = 0b1_1111_0100 (W8 W7 = 1 1, W6..W0 = 0x74), current 0x55:
    # 0 M1 M0 X X X W8 W7 | 0 W6..W0 | 0 I6..I0
    data = sm1.encode_update([(1, 500, 0x55)])
    assert len(data) == 4
    assert data[1:] == bytes([0b00100011, 0x74, 0x55])
    assert data[0] == 0x80 | (sm1.IDENT_UPDATE << 5) | ((1 + 500 + 0x55) % 32)


def test_replies() -> None:
    parser = sm1.ReplyParser()
    replies = parser.feed(bytes([0x01, 0x41, 0x81, 0xC1, 0xC0, 0x40, 0x7F]))
    expected = [(0, True), (1, True), (2, True), (3, True), (3, False), (1, False)]
    assert [(r.ident, r.ok) for r in replies] == expected
    assert parser.corrupt_bytes == 1
    assert sm1.encode_ack(sm1.IDENT_UPDATE, True) == b'\x41'


def random_command(rng: random.Random, channels: int) -> tuple:
    kind = rng.randrange(3)
    if kind == 0:
        args = (rng.randrange(8), rng.choice([0, rng.randint(10, 500)]), rng.randint(0, 127))
        return sm1.IDENT_SINGLE_PULSE, args, sm1.encode_single_pulse(*args)
    if kind == 1:
        pulses = tuple((rng.randint(0, 2), rng.choice([0, rng.randint(10, 500)]),
                        rng.randint(0, 127)) for _ in range(channels))
        return sm1.IDENT_UPDATE, pulses, sm1.encode_update(pulses)
    return sm1.IDENT_STOP, (), sm1.encode_stop()


def test_round_trip_random_commands() -> None:
    rng = random.Random(1)
    for _ in range(2000):
        channels = rng.randint(1, 8)
        ident, fields, data = random_command(rng, channels)
        parser = sm1.CommandParser()
        parser.update_channels = channels
        (command,) = parser.feed(data)
        assert (command.ident, command.checksum_ok, command.fields) == (ident, True, fields)


def test_round_trip_random_init() -> None:
    rng = random.Random(2)
    checked = 0
    while checked < 500:
        stim = rng.randint(1, 255)
        args = (rng.randint(0, 7), stim, stim & rng.randint(0, 255), rng.randint(0, 31),
                rng.randint(0, 2047))
        try:
            data = sm1.encode_init(*args)
        except sm1.ScienceMode1Error:
            continue
        (command,) = sm1.CommandParser().feed(data)
        assert command.fields == args and command.checksum_ok
        checked += 1


def is_subsequence(wanted: list, found: list) -> bool:
    iterator = iter(found)
    return all(any(w == f for f in iterator) for w in wanted)


def test_garbage_between_commands_loses_nothing_valid() -> None:
    rng = random.Random(3)
    for _ in range(300):
        channels = rng.randint(1, 8)
        parser = sm1.CommandParser()
        parser.update_channels = channels
        stream = bytearray()
        wanted = []
        for _ in range(rng.randint(1, 10)):
            stream += bytes(rng.randrange(256) for _ in range(rng.randint(0, 12)))
            ident, fields, data = random_command(rng, channels)
            stream += data
            wanted.append((ident, True, fields))
        found = []
        # Feed in random chunks: partial commands must complete across calls.
        index = 0
        while index < len(stream):
            size = rng.randint(1, 7)
            found += [(c.ident, c.checksum_ok, c.fields)
                      for c in parser.feed(bytes(stream[index:index + size]))]
            index += size
        assert is_subsequence(wanted, found)


def test_corrupted_checksum_is_detected() -> None:
    data = bytearray(sm1.encode_single_pulse(2, 200, 120))
    data[3] ^= 0x01  # current 120 -> 121: checksum no longer matches
    (command,) = sm1.CommandParser().feed(bytes(data))
    assert not command.checksum_ok


@pytest.mark.parametrize('call, message', [
    (lambda: sm1.encode_single_pulse(8, 200, 10), 'channel index'),
    (lambda: sm1.encode_single_pulse(0, 5, 10), 'pulse width'),
    (lambda: sm1.encode_single_pulse(0, 501, 10), 'pulse width'),
    (lambda: sm1.encode_single_pulse(0, 200, 128), 'current'),
    (lambda: sm1.encode_update([(3, 200, 10)]), 'mode'),
    (lambda: sm1.encode_update([]), 'at least one'),
    (lambda: sm1.encode_init(8, 1, 0, 7, 98), 'N_Factor'),
    (lambda: sm1.encode_init(0, 1, 2, 7, 98), 'subset'),
    (lambda: sm1.encode_init(0, 0, 0, 7, 98), 'Channel_Stim'),
    # 3 channels on module A need t2 >= 4.5 ms: Group_Time 5 gives 4.0 ms.
    (lambda: sm1.encode_init(0, 0x07, 0, 5, 98), 't2'),
    # t1 >= t2 + 1.5 ms: t2 = 5 ms needs t1 >= 6.5 ms; Main_Time 10 gives 6 ms.
    (lambda: sm1.encode_init(0, 0x01, 0, 7, 10), 't1'),
])
def test_parameter_errors(call, message: str) -> None:
    with pytest.raises(sm1.ScienceMode1Error, match=message):
        call()


def test_timing_boundaries_accepted() -> None:
    # Exactly at the constraints: 3 channels -> t2 = 4.5 ms (code 6); t1 = 6 ms (code 10).
    sm1.encode_init(0, 0x07, 0, 6, 10)
