"""
ScienceMode2 (RehaStim 2) codec: packet framing, command encoders and an incremental parser.

Every fact here is from docs/protocols.md, section "ScienceMode2". A packet is
``F0 | 81 CRC^55 | 81 LEN^55 | packet number | command | data ... | 0F``; any F0, 0F or 81 in the
number, command or data is sent as 81 followed by the byte XOR 55; CRC-8 (polynomial 0x07, init 0)
and LEN cover the stuffed bytes from the packet number up to the stop byte. Multi-byte fields are
MSB first. The same parser serves both ends of the link (host replies, device commands).
"""

from dataclasses import dataclass
from typing import List, Sequence, Tuple

from fes_common.contract import DEVICE_LIMITS, NUM_CHANNELS, SCIENCEMODE2

START = 0xF0
STOP = 0x0F
STUFF = 0x81
STUFF_KEY = 0x55
_SPECIAL = (START, STOP, STUFF)
_STUFFED_SPECIAL = tuple(b ^ STUFF_KEY for b in _SPECIAL)
MAX_DATA = 60               # command data < 61 bytes
# Longest frame between start and stop: CRC and LEN (2 bytes each) and a fully stuffed body.
MAX_FRAME = 4 + 2 * (2 + MAX_DATA)

# Command numbers (docs/protocols.md, command table)
INIT = 1
INIT_ACK = 2
UNKNOWN_COMMAND = 3
WATCHDOG = 4
GET_STIMULATION_MODE = 10
GET_STIMULATION_MODE_ACK = 11
INIT_CHANNEL_LIST_MODE = 30
INIT_CHANNEL_LIST_MODE_ACK = 31
START_CHANNEL_LIST_MODE = 32
START_CHANNEL_LIST_MODE_ACK = 33
STOP_CHANNEL_LIST_MODE = 34
STOP_CHANNEL_LIST_MODE_ACK = 35
SINGLE_PULSE = 36
SINGLE_PULSE_ACK = 37
STIMULATION_ERROR = 38

# Signed result bytes of every Ack
RESULT_OK = 0
RESULT_TRANSFER_ERROR = -1
RESULT_PARAMETER_ERROR = -2
RESULT_WRONG_MODE = -3
RESULT_BUSY = -8

# StimulationError codes
ERROR_EMERGENCY_SWITCH = -1   # emergency switch activated or not connected
ERROR_ELECTRODE = -2
ERROR_MODULE = -3

# Stimulation modes (GetStimulationModeAck)
MODE_START = 0
MODE_INITIALIZED = 1
MODE_STARTED = 2

PROTOCOL_VERSION = 1
_LIMITS = DEVICE_LIMITS[SCIENCEMODE2]   # pulse width 0..500 us, current 0..130 mA
MAX_PULSE_MODE = 2          # 0 single, 1 doublet, 2 triplet
MAX_LF_FACTOR = 7
MIN_T2_CODE = 13            # firmware minimum t2 = 8 ms = 13 * 0.5 ms + 1.5 ms
MAX_T2_CODE = 255           # one data byte
MAX_T1_CODE = 2048


class ScienceMode2Error(ValueError):
    """A ScienceMode2 parameter outside what the protocol or the device allows."""


def crc8_bitwise(data: bytes) -> int:
    """Return CRC-8 with polynomial 0x07, init 0x00, no reflection, no final XOR (bit by bit)."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


_CRC_TABLE = bytes(crc8_bitwise(bytes([i])) for i in range(256))


def crc8(data: bytes) -> int:
    """Return the same CRC-8 as ``crc8_bitwise``, a byte at a time through a table."""
    crc = 0
    for byte in data:
        crc = _CRC_TABLE[crc ^ byte]
    return crc


def stuff(data: bytes) -> bytes:
    """Escape F0, 0F and 81 as 81 followed by the byte XOR 55."""
    data = bytes(data)
    if all(data.find(special) < 0 for special in _SPECIAL):
        return data                 # the common case, scanned in C
    out = bytearray()
    for byte in data:
        if byte in _SPECIAL:
            out += bytes((STUFF, byte ^ STUFF_KEY))
        else:
            out.append(byte)
    return bytes(out)


def unstuff(data: bytes) -> bytes:
    """Undo ``stuff``; raise ScienceMode2Error on a dangling or invalid escape."""
    pieces = bytes(data).split(bytes((STUFF,)))
    out = bytearray(pieces[0])
    for piece in pieces[1:]:        # each piece follows an escape byte
        if not piece or piece[0] not in _STUFFED_SPECIAL:
            raise ScienceMode2Error('invalid stuffing escape')
        out.append(piece[0] ^ STUFF_KEY)
        out += piece[1:]
    return bytes(out)


def encode_packet(number: int, command: int, data: bytes = b'') -> bytes:
    """Frame one packet: start, stuffed CRC and LEN, stuffed body, stop."""
    if not 0 <= number <= 0xFF or not 0 <= command <= 0xFF:
        raise ScienceMode2Error('packet number and command must be bytes')
    if len(data) > MAX_DATA:
        raise ScienceMode2Error(f'command data of {len(data)} bytes exceeds {MAX_DATA}')
    body = stuff(bytes([number, command]) + bytes(data))
    return bytes([START, STUFF, crc8(body) ^ STUFF_KEY, STUFF, len(body) ^ STUFF_KEY]) + body \
        + bytes([STOP])


def signed_byte(value: int) -> int:
    """Return the two's-complement byte of a small signed result code."""
    if not -128 <= value <= 127:
        raise ScienceMode2Error(f'result {value} does not fit in a signed byte')
    return value & 0xFF


def to_signed(byte: int) -> int:
    """Return the signed value of a result byte."""
    return byte - 256 if byte & 0x80 else byte


def check_pulse(mode: int, pulse_width_us: int, current_ma: int) -> None:
    """Raise ScienceMode2Error unless the pulse parameters are in the protocol's ranges."""
    if not 0 <= mode <= MAX_PULSE_MODE:
        raise ScienceMode2Error(f'mode {mode} is not 0 (single), 1 (doublet) or 2 (triplet)')
    if not 0 <= pulse_width_us <= _LIMITS.max_pulse_width_us:
        raise ScienceMode2Error(f'pulse width {pulse_width_us} us is outside '
                                f'0..{_LIMITS.max_pulse_width_us:.0f}')
    if not 0 <= current_ma <= _LIMITS.max_current_ma:
        raise ScienceMode2Error(f'current {current_ma} mA is outside '
                                f'0..{_LIMITS.max_current_ma:.0f}')


def t1_ms(code: int) -> float:
    """Return the main period t1 (ms) of a code: code * 0.5 ms + 1 ms."""
    return code * 0.5 + 1.0


def t2_ms(code: int) -> float:
    """Return the inter-pulse interval t2 (ms) of a code: code * 0.5 ms + 1.5 ms."""
    return code * 0.5 + 1.5


def t1_code_for_period(period_ms: float) -> int:
    """Return the t1 code closest to ``period_ms``."""
    return int(round((period_ms - 1.0) / 0.5))


def check_timing(t2_code: int, t1_code: int, pulses_per_group: int = 1) -> None:
    """Raise ScienceMode2Error unless t2/t1 codes respect the firmware's constraints."""
    if not MIN_T2_CODE <= t2_code <= MAX_T2_CODE:
        raise ScienceMode2Error(
            f't2 code {t2_code} ({t2_ms(t2_code)} ms) is below the firmware minimum 8 ms '
            f'(code {MIN_T2_CODE}) or above {MAX_T2_CODE}')
    if not 0 <= t1_code <= MAX_T1_CODE:
        raise ScienceMode2Error(f't1 code {t1_code} is outside 0..{MAX_T1_CODE}')
    if t1_code and t1_ms(t1_code) < pulses_per_group * t2_ms(t2_code):
        raise ScienceMode2Error(
            f't1 = {t1_ms(t1_code)} ms is below {pulses_per_group} x t2 = {t2_ms(t2_code)} ms')


def encode_init(number: int, version: int = PROTOCOL_VERSION) -> bytes:
    """Encode the device's Init (sent every 500 ms until InitAck)."""
    return encode_packet(number, INIT, bytes([version]))


def encode_init_ack(number: int, result: int = RESULT_OK) -> bytes:
    """Encode the host's InitAck."""
    return encode_packet(number, INIT_ACK, bytes([signed_byte(result)]))


def encode_unknown_command(number: int, command: int) -> bytes:
    """Encode the device's UnknownCommand answer."""
    return encode_packet(number, UNKNOWN_COMMAND, bytes([command]))


def encode_watchdog(number: int) -> bytes:
    """Encode the host's Watchdog keep-alive."""
    return encode_packet(number, WATCHDOG)


def encode_get_stimulation_mode(number: int) -> bytes:
    """Encode GetStimulationMode."""
    return encode_packet(number, GET_STIMULATION_MODE)


def encode_get_stimulation_mode_ack(number: int, result: int, mode: int) -> bytes:
    """Encode the device's GetStimulationModeAck."""
    return encode_packet(number, GET_STIMULATION_MODE_ACK, bytes([signed_byte(result), mode]))


def encode_init_channel_list_mode(number: int, lf_factor: int, active_mask: int, lf_mask: int,
                                  t2_code: int, t1_code: int, pulses_per_group: int = 1,
                                  channel_execution: int = 0) -> bytes:
    """Encode InitChannelListMode; raise ScienceMode2Error on bad parameters."""
    if not 0 <= lf_factor <= MAX_LF_FACTOR:
        raise ScienceMode2Error(f'low-frequency factor {lf_factor} is outside 0..7')
    if not 0 < active_mask <= 0xFF:
        raise ScienceMode2Error(f'active channel mask 0x{active_mask:x} selects no channel')
    if not 0 <= lf_mask <= 0xFF or lf_mask & ~active_mask:
        raise ScienceMode2Error(f'low-frequency mask 0x{lf_mask:x} is not a subset of 0x'
                                f'{active_mask:x}')
    if channel_execution != 0:
        raise ScienceMode2Error('channel execution must be 0')
    check_timing(t2_code, t1_code, pulses_per_group)
    data = bytes([lf_factor, active_mask, lf_mask, t2_code, t1_code >> 8, t1_code & 0xFF,
                  channel_execution])
    return encode_packet(number, INIT_CHANNEL_LIST_MODE, data)


def pulse_bytes(mode: int, pulse_width_us: int, current_ma: int) -> bytes:
    """Return the 4 data bytes of one channel: mode, width MSB, width LSB, current."""
    check_pulse(mode, pulse_width_us, current_ma)
    return bytes([mode, pulse_width_us >> 8, pulse_width_us & 0xFF, current_ma])


def encode_start_channel_list_mode(number: int,
                                   pulses: Sequence[Tuple[int, int, int]]) -> bytes:
    """Encode StartChannelListMode from (mode, width us, current mA) per active channel."""
    if not 0 < len(pulses) <= NUM_CHANNELS:
        raise ScienceMode2Error(f'{len(pulses)} channels: need 1..8')
    data = b''.join(pulse_bytes(*pulse) for pulse in pulses)
    return encode_packet(number, START_CHANNEL_LIST_MODE, data)


def encode_stop_channel_list_mode(number: int) -> bytes:
    """Encode StopChannelListMode."""
    return encode_packet(number, STOP_CHANNEL_LIST_MODE)


def encode_single_pulse(number: int, channel: int, pulse_width_us: int,
                        current_ma: int) -> bytes:
    """Encode SinglePulse on a 0-based channel."""
    if not 0 <= channel < NUM_CHANNELS:
        raise ScienceMode2Error(f'channel index {channel} is outside 0..7')
    check_pulse(0, pulse_width_us, current_ma)
    data = bytes([channel, pulse_width_us >> 8, pulse_width_us & 0xFF, current_ma])
    return encode_packet(number, SINGLE_PULSE, data)


def encode_ack(number: int, ack_command: int, result: int) -> bytes:
    """Encode an Ack that carries only a result byte."""
    return encode_packet(number, ack_command, bytes([signed_byte(result)]))


def encode_stimulation_error(number: int, code: int) -> bytes:
    """Encode the device's unsolicited StimulationError."""
    return encode_packet(number, STIMULATION_ERROR, bytes([signed_byte(code)]))


def decode_pulses(data: bytes) -> List[Tuple[int, int, int]]:
    """Decode StartChannelListMode data into (mode, width, current); raise on a bad length."""
    if len(data) % 4 or not data:
        raise ScienceMode2Error(f'{len(data)} data bytes is not a whole number of channels')
    return [(data[i], (data[i + 1] << 8) | data[i + 2], data[i + 3])
            for i in range(0, len(data), 4)]


@dataclass(frozen=True)
class Packet:
    """A decoded packet; ``error`` is empty if CRC and LEN matched."""

    number: int
    command: int
    data: bytes
    error: str = ''


class PacketParser:
    """
    Incremental packet parser with resynchronisation.

    The bytes after the 0x81 of the CRC and LEN fields are literal (they may equal F0 or 0F).
    In the body only the three valid escapes may follow 0x81, and F0 or 0F are always framing,
    so a second start before a stop restarts the packet. A frame that fails (bad escape, LEN, CRC
    or too long) is counted and the search for a start resumes one byte after its start, so a
    valid packet hidden behind a false start is still found. Frames whose CRC or LEN is wrong but
    whose body decodes are returned with ``error`` set (so a device can answer them with -1) and
    are rescanned in the same way.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.garbage_bytes = 0
        self.crc_errors = 0
        self.framing_errors = 0

    def feed(self, data: bytes) -> List[Packet]:
        """Consume bytes and return every packet (good or with a CRC/LEN error) completed."""
        self._buffer += data
        packets: List[Packet] = []
        while True:
            start = self._buffer.find(START)
            if start < 0:
                self.garbage_bytes += len(self._buffer)
                self._buffer.clear()
                return packets
            if start:
                self.garbage_bytes += start
                del self._buffer[:start]
            status, end = self._scan()
            if status == 'partial':
                return packets
            if status == 'restart':
                self.framing_errors += 1
                del self._buffer[:end]
                continue
            packet = self._decode(bytes(self._buffer[1:end]))
            if packet is None:
                self.framing_errors += 1
                del self._buffer[:1]
                continue
            packets.append(packet)
            if packet.error:
                # A valid packet may hide behind a false start: rescan after this start.
                self.crc_errors += 1
                del self._buffer[:1]
            else:
                del self._buffer[:end + 1]

    def _scan(self) -> Tuple[str, int]:
        """Find the end of the frame at buffer[0]: ('stop' | 'partial' | 'restart', index)."""
        buffer = self._buffer
        if len(buffer) > 1 and buffer[1] != STUFF:
            return 'restart', 1
        if len(buffer) > 3 and buffer[3] != STUFF:
            return 'restart', 1
        # Fast path, scanned in C: no escape before the first stop or start byte, so every
        # byte up to it is plain (_scan_bytewise gives the same answer, a byte at a time).
        ends = [i for i in (buffer.find(STOP, 5), buffer.find(START, 5)) if i >= 0]
        end = min(ends) if ends else len(buffer)
        if buffer.find(STUFF, 5, end) >= 0:
            return self._scan_bytewise()
        if max(end, 5) > MAX_FRAME + (0 if ends else 1):
            return 'restart', 1
        if not ends:
            return 'partial', 0
        return ('stop' if buffer[end] == STOP else 'restart'), end

    def _scan_bytewise(self) -> Tuple[str, int]:
        """``_scan`` after its header checks, one byte at a time (frames with escapes)."""
        buffer = self._buffer
        index = 5
        while index < len(buffer):
            byte = buffer[index]
            if index > MAX_FRAME:
                return 'restart', 1
            if byte == STOP:
                return 'stop', index
            if byte == START:
                return 'restart', index
            if byte == STUFF:
                if index + 1 >= len(buffer):
                    return 'partial', 0
                if buffer[index + 1] not in _STUFFED_SPECIAL:
                    return 'restart', 1
                index += 2
            else:
                index += 1
        return 'partial', 0

    @staticmethod
    def _decode(frame: bytes) -> 'Packet | None':
        """Decode the bytes between start and stop; None if the body is not a packet."""
        body = frame[4:]
        try:
            plain = unstuff(body)
        except ScienceMode2Error:
            return None
        if len(plain) < 2 or len(plain) - 2 > MAX_DATA:
            return None
        crc = frame[1] ^ STUFF_KEY
        length = frame[3] ^ STUFF_KEY
        error = ''
        if length != len(body):
            error = f'LEN {length} != {len(body)} stuffed bytes'
        elif crc != crc8(body):
            error = f'CRC 0x{crc:02x} != 0x{crc8(body):02x}'
        return Packet(plain[0], plain[1], plain[2:], error)
