"""
Fuzz: 72,000 hostile commands per protocol, and not one value on the wire above its limit.

Each protocol is fuzzed in two independent runs of 36,000 commands (two seeds), so that the
suite's two workers share the work.

In-process (fast): the command filter, the envelope, the device I/O logic (guardian, link,
encoder) and the emulated device, with
the host's bytes decoded again by an independent parser. test_graph.py runs a shorter fuzz
through the real nodes and a pty.
"""

import math
import random
from typing import List, Tuple

from fes_common.contract import DEVICE_LIMITS
from fes_common.testing import load_test_helper
from fes_stimulator import sciencemode1 as sm1
from fes_stimulator import sciencemode2 as sm2
import pytest

loopback_rig = load_test_helper(__file__, 'loopback_rig')

COMMANDS = 36_000         # per run; two runs (seeds) per protocol
ACTIVE = loopback_rig.ACTIVE
WIDTH_LIMITS = loopback_rig.WIDTH_LIMITS
CURRENT_LIMITS = [110.0, 100.0, 90.0, 0.0, 126.0, 80.0, 60.0, 0.0]
HOSTILE = [math.nan, math.inf, -math.inf, -1e30, -1.0, -1e-300, 0.0, 1e-300, 5.0, 9.999,
           10.0, 180.5, 250.0000001, 320.5, 499.9, 500.0, 501.0, 1e4, 3.4e38, 1e308, 2.0 ** 31]


def hostile_values(rng: random.Random, limits: List[float]) -> List[float]:
    length = 8 if rng.random() < 0.9 else rng.choice([0, 1, 7, 9, 12])
    values = []
    for channel in range(length):
        roll = rng.random()
        if roll < 0.4:
            values.append(rng.choice(HOSTILE))
        elif roll < 0.7:
            limit = limits[channel % 8]
            values.append(limit + rng.uniform(-2.0, 2.0))
        else:
            values.append(rng.uniform(0.0, 1000.0))
    return values


def decode_wire(protocol: str, wire: bytes) -> List[List[Tuple[int, int, int]]]:
    """Decode every update on the wire into per-channel (channel, width, current)."""
    updates = []
    if protocol == 'sciencemode1':
        parser = sm1.CommandParser()
        channels: List[int] = []
        for command in parser.iter_feed(wire):
            assert command.checksum_ok
            if command.ident == sm1.IDENT_INIT:
                channels = sm1.channels_of_mask(command.fields[1])
                parser.update_channels = len(channels)
            elif command.ident == sm1.IDENT_UPDATE:
                assert len(command.fields) == len(channels) > 0
                updates.append([(c, w, i) for c, (_, w, i) in zip(channels, command.fields)])
        assert parser.garbage_bytes == 0 and parser.framing_errors == 0
    else:
        parser = sm2.PacketParser()
        for packet in parser.feed(wire):
            assert not packet.error
            if packet.command == sm2.START_CHANNEL_LIST_MODE:
                updates.append([(c, w, i) for c, (_, w, i)
                                in zip(ACTIVE, sm2.decode_pulses(packet.data))])
        assert parser.garbage_bytes == 0 and parser.crc_errors == 0
    return updates


@pytest.mark.slow
@pytest.mark.parametrize('seed', [2026, 2027])
@pytest.mark.parametrize('protocol', ['sciencemode1', 'sciencemode2'])
def test_hostile_commands_never_exceed_limits(protocol: str, seed: int) -> None:
    rng = random.Random(seed)
    rig = loopback_rig.Rig(protocol, max_current_ma=CURRENT_LIMITS,
                           rise_pulse_width_us_s=5000.0, rise_current_ma_s=2000.0,
                           command_timeout_s=0.1, hold_s=0.5, ramp_down_s=2.0)
    rig.transport.record = True
    device, transport, link, envelope, core = (rig.device, rig.transport, rig.link,
                                               rig.envelope, rig.core)
    t = 0.0

    def tick() -> None:
        rig.t = rig.wall = transport.t_s = t
        rig.port.tick(t)
        core.tick(t)
    for _ in range(200):
        t += 0.01
        tick()
    assert core.activate(t)[0]
    core.set_phase(t, 2)
    sequence = 0
    width_limit, current_limit = envelope.config.limits()
    for index in range(COMMANDS):
        roll = rng.random()
        if roll < 0.2:
            pass                                   # a burst: same instant
        elif roll < 0.985:
            t += rng.choice([1e-4, 0.005, 0.01, 0.01, 0.02])
        else:                                      # silences: hold and ramp-down
            for _ in range(rng.choice([15, 70, 200])):
                t += 0.01                          # the node's timer goes on meanwhile
                tick()
        rig.t = rig.wall = transport.t_s = t
        # In order, with gaps, or one-off repeated, old and far-away (half a wrap) sequences.
        roll = rng.random()
        if roll < 0.85:
            sequence = (sequence + rng.choice([1, 1, 1, 2, 1000])) % 2 ** 32
            sent = sequence
        else:
            sent = (sequence + rng.choice([0, -1, -5, 2 ** 31, 2 ** 31 + 7])) % 2 ** 32
        phase = 2 if rng.random() < 0.95 else rng.choice([0, 1, 3, 4, 5, 6, 255])
        stamp = t if rng.random() < 0.95 else t + rng.choice([-1.0, -0.2, 0.5, math.nan])
        core.command(t, stamp, 'fuzz', phase, sent, hostile_values(rng, width_limit),
                     hostile_values(rng, current_limit))
        if index % 4 == 0:
            tick()
        if index % 5000 == 4999:
            core.emergency_stop(t)
            core.rearm(t)
        if index % 20000 == 19999 and link.faulted:
            core.rearm(t)
        for delivery in device.pop_deliveries():
            for c in range(8):
                assert delivery.pulse_width_us[c] <= width_limit[c]
                assert delivery.current_ma[c] <= current_limit[c]
    assert not link.faulted, link.fault
    updates = decode_wire(protocol, bytes(transport.wire))
    assert len(updates) > COMMANDS // 2     # most commands reached the wire
    highest = [0] * 8
    for update in updates:
        for channel, width, current in update:
            assert width <= width_limit[channel], (channel, width)
            assert current <= current_limit[channel], (channel, current)
            assert width == 0 or width >= DEVICE_LIMITS[protocol].min_pulse_width_us
            highest[channel] = max(highest[channel], width)
    # Not vacuous: the limits themselves were reached on the mapped channels.
    assert [highest[c] for c in ACTIVE] == [math.floor(width_limit[c]) for c in ACTIVE]
    assert envelope.nonfinite_values > 0 and envelope.values_clamped > 0
    assert core.commands_rejected > 0
