"""
ScienceMode1 (RehaStim 1) codec: host command encoders, reply parsing, host command parsing.

Every fact here is from docs/protocols.md, section "ScienceMode1". Commands are bit-packed:
their fields are concatenated MSB-first and cut into 7-bit groups; the first byte of a command
has bit 7 set, every following byte has bit 7 clear. The device answers every command with one
byte: bits 7..6 = the Ident of the acknowledged command, bit 0 = 1 OK / 0 error.
"""

from dataclasses import dataclass
from typing import Iterable, Iterator, List, Optional, Sequence, Tuple

from fes_common.contract import DEVICE_LIMITS, NUM_CHANNELS, SCIENCEMODE1

IDENT_INIT = 0
IDENT_UPDATE = 1
IDENT_STOP = 2
IDENT_SINGLE_PULSE = 3

STOP_BYTE = 0xC0            # the whole Stop command (docs/protocols.md, Stop)
INIT_LENGTH = 6             # bytes of an Init (42 bits in 7-bit groups)
SINGLE_PULSE_LENGTH = 4     # bytes of a Single pulse (28 bits)
UPDATE_CHANNEL_LENGTH = 3   # bytes per channel field of an Update (21 bits)

_LIMITS = DEVICE_LIMITS[SCIENCEMODE1]   # pulse width 0 or 10..500 us
MAX_CURRENT_FIELD_MA = 127  # 7-bit current field (the device itself stops at 126 mA)
MAX_MODE = 2                # 0 single, 1 doublet, 2 triplet
MAX_N_FACTOR = 7            # 3-bit low-frequency factor
MAX_GROUP_TIME = 31         # 5-bit code
MAX_MAIN_TIME = 2047        # 11-bit code
MODULE_CHANNEL_TIME_MS = 1.5  # t2 >= 1.5 ms * active channels per current source
MAIN_TIME_MARGIN_MS = 1.5     # t1 >= n_pulses * t2 + 1.5 ms


class ScienceMode1Error(ValueError):
    """A ScienceMode1 parameter outside what the protocol or the device allows."""


def main_period_ms(main_time: int) -> float:
    """Return t1 (ms) of a Main_Time code: code * 0.5 ms + 1 ms."""
    return main_time * 0.5 + 1.0


def group_time_ms(group_time: int) -> float:
    """Return t2 (ms) of a Group_Time code: code * 0.5 ms + 1.5 ms."""
    return group_time * 0.5 + 1.5


def main_time_for_period(period_ms: float) -> int:
    """Return the Main_Time code whose t1 is closest to ``period_ms``."""
    return int(round((period_ms - 1.0) / 0.5))


def group_time_for_period(period_ms: float) -> int:
    """Return the smallest Group_Time code whose t2 is at least ``period_ms``."""
    code = (period_ms - 1.5) / 0.5
    return max(0, int(code) if code == int(code) else int(code) + 1)


def channels_of_mask(mask: int) -> List[int]:
    """Return the 0-based channel indices set in a channel mask (bit 0 = channel 1)."""
    return [c for c in range(NUM_CHANNELS) if mask >> c & 1]


def pack_fields(fields: Iterable[Tuple[int, int]]) -> bytes:
    """
    Pack (value, bit count) fields MSB-first into 7-bit groups.

    The first byte gets bit 7 = 1, every other byte bit 7 = 0; the last group is padded with 0.
    """
    bits = 0
    count = 0
    for value, width in fields:
        if value < 0 or value >> width:
            raise ScienceMode1Error(f'value {value} does not fit in {width} bits')
        bits = (bits << width) | value
        count += width
    groups = -(-count // 7)
    bits <<= groups * 7 - count
    out = bytearray((bits >> (7 * (groups - 1 - i))) & 0x7F for i in range(groups))
    out[0] |= 0x80
    return bytes(out)


def unpack_fields(data: bytes, widths: Sequence[int]) -> List[int]:
    """Unpack fields of the given bit widths from a 7-bit-group command (inverse of pack)."""
    bits = 0
    for byte in data:
        bits = (bits << 7) | (byte & 0x7F)
    remaining = 7 * len(data)
    values = []
    for width in widths:
        remaining -= width
        if remaining < 0:
            raise ScienceMode1Error('command too short for its fields')
        values.append((bits >> remaining) & ((1 << width) - 1))
    return values


def check_pulse(pulse_width_us: int, current_ma: int, mode: int = 0) -> None:
    """Raise ScienceMode1Error unless the pulse fits the protocol's ranges."""
    if not (pulse_width_us == 0
            or _LIMITS.min_pulse_width_us <= pulse_width_us <= _LIMITS.max_pulse_width_us):
        raise ScienceMode1Error(
            f'pulse width {pulse_width_us} us is not 0 or {_LIMITS.min_pulse_width_us:.0f}..'
            f'{_LIMITS.max_pulse_width_us:.0f} us')
    if not 0 <= current_ma <= MAX_CURRENT_FIELD_MA:
        raise ScienceMode1Error(f'current {current_ma} mA is outside 0..{MAX_CURRENT_FIELD_MA}')
    if not 0 <= mode <= MAX_MODE:
        raise ScienceMode1Error(f'mode {mode} is not 0 (single), 1 (doublet) or 2 (triplet)')


def check_timing(channel_stim: int, group_time: int, main_time: int,
                 pulses_per_group: int = 1) -> None:
    """
    Raise ScienceMode1Error unless t1/t2 satisfy the constraints of the description.

    t2 >= 1.5 ms * max(active channels on module A, on module B) and
    t1 >= pulses_per_group * t2 + 1.5 ms.
    """
    active = channels_of_mask(channel_stim)
    per_module = max(sum(1 for c in active if c < 4), sum(1 for c in active if c >= 4))
    t2 = group_time_ms(group_time)
    t1 = main_period_ms(main_time)
    if t2 < MODULE_CHANNEL_TIME_MS * per_module:
        raise ScienceMode1Error(
            f't2 = {t2} ms is below 1.5 ms x {per_module} active channels of one module')
    if t1 < pulses_per_group * t2 + MAIN_TIME_MARGIN_MS:
        raise ScienceMode1Error(
            f't1 = {t1} ms is below {pulses_per_group} x t2 ({t2} ms) + 1.5 ms')


def encode_init(n_factor: int, channel_stim: int, channel_lf: int, group_time: int,
                main_time: int, pulses_per_group: int = 1) -> bytes:
    """Encode Init (channel list set-up); raise ScienceMode1Error on bad parameters."""
    if not 0 <= n_factor <= MAX_N_FACTOR:
        raise ScienceMode1Error(f'N_Factor {n_factor} is outside 0..{MAX_N_FACTOR}')
    if not 0 < channel_stim <= 0xFF:
        raise ScienceMode1Error(f'Channel_Stim 0x{channel_stim:x} must select 1..8 channels')
    if not 0 <= channel_lf <= 0xFF or channel_lf & ~channel_stim:
        raise ScienceMode1Error(
            f'Channel_Lf 0x{channel_lf:x} must be a subset of Channel_Stim 0x{channel_stim:x}')
    if not 0 <= group_time <= MAX_GROUP_TIME:
        raise ScienceMode1Error(f'Group_Time {group_time} is outside 0..{MAX_GROUP_TIME}')
    if not 0 <= main_time <= MAX_MAIN_TIME:
        raise ScienceMode1Error(f'Main_Time {main_time} is outside 0..{MAX_MAIN_TIME}')
    check_timing(channel_stim, group_time, main_time, pulses_per_group)
    check = (n_factor + channel_stim + channel_lf + group_time + main_time) % 8
    return pack_fields([(IDENT_INIT, 2), (check, 3), (n_factor, 3), (channel_stim, 8),
                        (channel_lf, 8), (0, 2), (group_time, 5), (main_time, 11)])


def encode_update(pulses: Sequence[Tuple[int, int, int]]) -> bytes:
    """
    Encode Update from (mode, pulse width us, current mA), one per channel of Channel_Stim.

    The channels are those of the last Init, in increasing channel order.
    """
    if not pulses:
        raise ScienceMode1Error('Update needs at least one channel')
    fields = []
    check = 0
    for mode, width, current in pulses:
        check_pulse(width, current, mode)
        check += mode + width + current
        fields += [(mode, 2), (0, 3), (width, 9), (current, 7)]
    return pack_fields([(IDENT_UPDATE, 2), (check % 32, 5)] + fields)


def encode_stop() -> bytes:
    """Encode Stop: the single byte 0xC0."""
    return bytes([STOP_BYTE])


def encode_single_pulse(channel: int, pulse_width_us: int, current_ma: int) -> bytes:
    """Encode Single pulse on a 0-based channel (0..7 = channel 1..8)."""
    if not 0 <= channel < NUM_CHANNELS:
        raise ScienceMode1Error(f'channel index {channel} is outside 0..7')
    check_pulse(pulse_width_us, current_ma)
    check = (channel + pulse_width_us + current_ma) % 32
    return pack_fields([(IDENT_SINGLE_PULSE, 2), (check, 5), (channel, 3), (0, 2),
                        (pulse_width_us, 9), (current_ma, 7)])


def encode_ack(ident: int, ok: bool) -> bytes:
    """Encode the device's one-byte reply to a command of the given Ident."""
    return bytes([(ident << 6) | (1 if ok else 0)])


@dataclass(frozen=True)
class Reply:
    """One device reply byte: the acknowledged Ident and whether the command was accepted."""

    ident: int
    ok: bool


def decode_reply(byte: int) -> Optional[Reply]:
    """Decode a reply byte; return None if bits 5..1 (always 0) are set, i.e. it is corrupt."""
    if byte & 0x3E:
        return None
    return Reply(ident=byte >> 6, ok=bool(byte & 1))


@dataclass(frozen=True)
class Command:
    """A host command as the device decodes it."""

    ident: int
    checksum_ok: bool
    # Init: n_factor, channel_stim, channel_lf, group_time, main_time; Single pulse: channel,
    # pulse width, current; Update: a tuple of (mode, width, current) per channel.
    fields: tuple
    raw: bytes


def decode_command(raw: bytes, update_channels: int) -> Command:
    """Decode one complete host command (its length already checked by the parser)."""
    ident = (raw[0] >> 5) & 0x3
    if ident == IDENT_STOP:
        return Command(IDENT_STOP, raw == bytes([STOP_BYTE]), (), raw)
    if ident == IDENT_INIT:
        _, check, n, stim, lf, _, group, main = unpack_fields(raw, [2, 3, 3, 8, 8, 2, 5, 11])
        ok = check == (n + stim + lf + group + main) % 8
        return Command(IDENT_INIT, ok, (n, stim, lf, group, main), raw)
    if ident == IDENT_SINGLE_PULSE:
        _, check, channel, _, width, current = unpack_fields(raw, [2, 5, 3, 2, 9, 7])
        ok = check == (channel + width + current) % 32
        return Command(IDENT_SINGLE_PULSE, ok, (channel, width, current), raw)
    values = unpack_fields(raw, [2, 5] + [2, 3, 9, 7] * update_channels)
    check = values[1]
    pulses = tuple((values[2 + 4 * i], values[4 + 4 * i], values[5 + 4 * i])
                   for i in range(update_channels))
    total = sum(mode + width + current for mode, width, current in pulses)
    return Command(IDENT_UPDATE, check == total % 32, pulses, raw)


def command_length(first_byte: int, update_channels: int) -> int:
    """Return the length in bytes of the command that starts with ``first_byte``."""
    ident = (first_byte >> 5) & 0x3
    if ident == IDENT_STOP:
        return 1
    if ident == IDENT_INIT:
        return INIT_LENGTH
    if ident == IDENT_SINGLE_PULSE:
        return SINGLE_PULSE_LENGTH
    return 1 + UPDATE_CHANNEL_LENGTH * update_channels


class CommandParser:
    """
    Incremental parser of host commands, as the device reads them from its serial line.

    A byte with bit 7 set starts a command; a new start before a command is complete drops the
    partial one (counted in ``framing_errors``); bytes without a start are counted in
    ``garbage_bytes``. ``update_channels`` (the channel count of the last accepted Init) fixes
    the length of an Update, so a device must execute each command before the next is parsed
    (``iter_feed``).
    """

    def __init__(self) -> None:
        self.update_channels = 0
        self.framing_errors = 0
        self.garbage_bytes = 0
        self._buffer = bytearray()
        self._expected = 0

    def feed(self, data: bytes) -> List[Command]:
        """Consume bytes and return the commands completed by them."""
        return list(self.iter_feed(data))

    def iter_feed(self, data: bytes) -> Iterator[Command]:
        """
        Consume bytes, yielding each command as soon as it is complete.

        The consumer may change ``update_channels`` between commands (an Init followed by an
        Update in one write), which a list returned at the end would miss.
        """
        for byte in data:
            if byte & 0x80:
                if self._buffer:
                    self.framing_errors += 1
                self._buffer = bytearray([byte])
                self._expected = command_length(byte, self.update_channels)
            elif self._buffer:
                self._buffer.append(byte)
            else:
                self.garbage_bytes += 1
                continue
            if len(self._buffer) == self._expected:
                raw = bytes(self._buffer)
                self._buffer = bytearray()
                yield decode_command(raw, self.update_channels)


class ReplyParser:
    """Incremental parser of the device's one-byte replies; corrupt bytes are counted."""

    def __init__(self) -> None:
        self.corrupt_bytes = 0

    def feed(self, data: bytes) -> List[Reply]:
        """Consume bytes and return the valid replies among them."""
        replies = []
        for byte in data:
            reply = decode_reply(byte)
            if reply is None:
                self.corrupt_bytes += 1
            else:
                replies.append(reply)
        return replies
