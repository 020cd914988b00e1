"""
The host side of the serial link: open the port, shake hands, send updates, check acks.

``StimulatorLink`` is plain Python (no ROS) and does no waiting: every method takes the time and
returns at once; ``poll(now_s)`` reads what arrived, matches acks, detects missing acks, sends the
ScienceMode2 keep-alive and reconnects with exponential back-off. The protocol specifics live in
``ScienceMode1Protocol`` and ``ScienceMode2Protocol``. A transport is anything with
``write(bytes)``, ``read() -> bytes`` (non-blocking) and ``close()``: a pyserial port
(``open_serial``) or, in tests, an in-process emulator.
"""

import collections
from dataclasses import dataclass
import enum
import os
import termios
import time
from typing import Callable, Deque, Dict, List, Optional, Protocol, Sequence, Tuple

from fes_stimulator import sciencemode1 as sm1
from fes_stimulator import sciencemode2 as sm2


class Transport(Protocol):
    """A byte link to the device."""

    def write(self, data: bytes) -> None:
        """Write all bytes."""

    def read(self) -> bytes:
        """Return the bytes available now (maybe none), without blocking."""

    def close(self) -> None:
        """Release the port."""


class SerialTransport:
    """
    A pyserial port with the serial settings of the protocol (docs/sciencemode.md).

    pyserial configures the port (baud rate, parity, stop bits, flow control); writes go
    straight to its non-blocking file descriptor, so a write never waits (a blocking write with
    RTS/CTS held off would stall the node, e-stop included; pyserial's write timeout also trips
    when a loaded kernel is slow to report room). Bytes the driver cannot take at once wait in a
    backlog, flushed at every write and read; a backlog older than ``STALL_S`` means the device
    stopped reading, and is reported as a lost port.
    """

    READ_SIZE = 4096
    STALL_S = 1.0

    SETTINGS = {
        # 115200 baud, 8N2, RTS/CTS
        'sciencemode1': {'baudrate': 115200, 'parity': 'N', 'stopbits': 2, 'rtscts': True},
        # 460800 baud, 8E1, no flow control
        'sciencemode2': {'baudrate': 460800, 'parity': 'E', 'stopbits': 1, 'rtscts': False},
    }

    def __init__(self, port: str, protocol: str) -> None:
        import serial  # pyserial: imported here so the pure modules do not need it
        settings = dict(self.SETTINGS[protocol])
        if os.path.realpath(port).startswith('/dev/pts/'):
            # A pseudo-terminal (the emulator) has no parity: Linux drops PARENB, and then
            # refuses it with EINVAL when the port is opened a second time.
            settings['parity'] = 'N'
        self._serial = serial.Serial(port, bytesize=8, timeout=0, exclusive=True, **settings)
        self._backlog = bytearray()
        self._backlog_since = 0.0

    def write(self, data: bytes) -> None:
        """Hand the bytes to the driver now (or queue them); raise OSError if the port is gone."""
        if not self._backlog:
            self._backlog_since = time.monotonic()
        self._backlog += data
        self._flush()

    def _flush(self) -> None:
        while self._backlog:
            try:
                written = os.write(self._serial.fd, self._backlog)
            except BlockingIOError:
                written = 0
            if written == 0:
                if time.monotonic() - self._backlog_since > self.STALL_S:
                    raise OSError(f'serial output stalled for {self.STALL_S} s')
                return
            del self._backlog[:written]
            self._backlog_since = time.monotonic()

    def read(self) -> bytes:
        """
        Return the bytes waiting in the input buffer (after flushing the output backlog).

        ``read`` (select, then os.read) rather than ``in_waiting`` (an ioctl), because a hung-up
        port (unplugged adapter, closed pty) shows only as an error of os.read.
        """
        self._flush()
        return self._serial.read(self.READ_SIZE)

    def close(self) -> None:
        """Close the port, ignoring errors of an already vanished one."""
        try:
            self._serial.close()
        except OSError:
            pass


class LinkState(enum.IntEnum):
    """Link states; the values are those of fes_msgs/StimulatorState DEVICE_*."""

    DISCONNECTED = 0
    CONNECTING = 1
    READY = 2
    STIMULATING = 3


@dataclass(frozen=True)
class LinkConfig:
    """What the link needs to know besides the port."""

    protocol: str
    active_channels: Sequence[int]        # 0-based channels in the channel list
    frequency_hz: float = 20.0
    ack_timeout_s: float = 0.2            # SM2 maximum response time is 100 ms
    max_consecutive_errors: int = 3       # missing/corrupt/unmatched acks in a row -> fault
    keepalive_s: float = 0.3              # SM2: a valid packet well inside the 1200 ms watchdog
    handshake_timeout_s: float = 2.5      # SM2 device sends Init every 500 ms
    backoff_initial_s: float = 0.25
    backoff_max_s: float = 4.0


class LinkCounters:
    """Counters reported on stim/state and /diagnostics."""

    def __init__(self) -> None:
        self.crc_errors = 0
        self.missing_acks = 0
        self.device_errors = 0
        self.reconnects = 0
        self.packets_sent = 0


class ScienceMode1Protocol:
    """ScienceMode1 specifics: Init/Update/Stop, FIFO matching of one-byte acks."""

    name = 'sciencemode1'

    def __init__(self, config: LinkConfig) -> None:
        self.channels = sorted(config.active_channels)
        mask = sum(1 << c for c in self.channels)
        per_module = max(sum(1 for c in self.channels if c < 4),
                         sum(1 for c in self.channels if c >= 4))
        group_time = sm1.group_time_for_period(sm1.MODULE_CHANNEL_TIME_MS * per_module)
        main_time = sm1.main_time_for_period(1000.0 / config.frequency_hz)
        # Raises ScienceMode1Error now if the frequency and channel count do not fit.
        self._init = sm1.encode_init(0, mask, 0, group_time, main_time)
        self.parser = sm1.ReplyParser()

    def handshake(self, now_s: float) -> List[Tuple[bytes, str]]:
        """Probe the device with Stop; its ack completes the handshake."""
        return [(sm1.encode_stop(), 'stop')]

    def start(self, width: Sequence[int], current: Sequence[int]) -> List[Tuple[bytes, str]]:
        """Return the packets that start the channel list with these values."""
        return [(self._init, 'init')] + self.update(width, current)

    def update(self, width: Sequence[int], current: Sequence[int]) -> List[Tuple[bytes, str]]:
        """Return the Update packet of these values."""
        return [(sm1.encode_update([(0, width[c], current[c]) for c in self.channels]),
                 'update')]

    def stop(self) -> List[Tuple[bytes, str]]:
        """Return the Stop packet."""
        return [(sm1.encode_stop(), 'stop')]

    def keepalive(self) -> List[Tuple[bytes, str]]:
        """ScienceMode1 has no watchdog: nothing to send."""
        return []

    def idle(self) -> List[Tuple[bytes, str]]:
        """Return the packet that answers a command while stopped: Stop (a no-op then)."""
        return self.stop()


class ScienceMode2Protocol:
    """ScienceMode2 specifics: packet numbers, InitAck handshake, Watchdog keep-alive."""

    name = 'sciencemode2'

    def __init__(self, config: LinkConfig) -> None:
        self.channels = sorted(config.active_channels)
        self._mask = sum(1 << c for c in self.channels)
        self._t1_code = sm2.t1_code_for_period(1000.0 / config.frequency_hz)
        # Raises ScienceMode2Error now if the frequency does not fit (t1 >= t2 = 8 ms).
        sm2.encode_init_channel_list_mode(0, 0, self._mask, 0, sm2.MIN_T2_CODE, self._t1_code)
        self.parser = sm2.PacketParser()
        self.number = 0

    def _next(self) -> int:
        number = self.number
        self.number = (self.number + 1) % 256
        return number

    def start(self, width: Sequence[int], current: Sequence[int]) -> List[Tuple[bytes, str]]:
        """Return InitChannelListMode and StartChannelListMode with these values."""
        init = sm2.encode_init_channel_list_mode(self._next(), 0, self._mask, 0,
                                                 sm2.MIN_T2_CODE, self._t1_code)
        return [(init, 'init')] + self.update(width, current)

    def update(self, width: Sequence[int], current: Sequence[int]) -> List[Tuple[bytes, str]]:
        """Return StartChannelListMode (start and update) with these values."""
        pulses = [(0, width[c], current[c]) for c in self.channels]
        return [(sm2.encode_start_channel_list_mode(self._next(), pulses), 'update')]

    def stop(self) -> List[Tuple[bytes, str]]:
        """Return StopChannelListMode."""
        return [(sm2.encode_stop_channel_list_mode(self._next()), 'stop')]

    def keepalive(self) -> List[Tuple[bytes, str]]:
        """Return a Watchdog packet."""
        return [(sm2.encode_watchdog(self._next()), 'watchdog')]

    def idle(self) -> List[Tuple[bytes, str]]:
        """Return the packet that answers a command while stopped: Watchdog."""
        return self.keepalive()

    def init_ack(self) -> bytes:
        """Return the InitAck answering the device's Init."""
        return sm2.encode_init_ack(self._next(), sm2.RESULT_OK)


_SM2_ACK_OF = {'init': sm2.INIT_CHANNEL_LIST_MODE_ACK, 'update': sm2.START_CHANNEL_LIST_MODE_ACK,
               'stop': sm2.STOP_CHANNEL_LIST_MODE_ACK}
_SM2_ERRORS = {sm2.ERROR_EMERGENCY_SWITCH: 'emergency switch activated or not connected',
               sm2.ERROR_ELECTRODE: 'electrode error',
               sm2.ERROR_MODULE: 'stimulation module error'}
_SM1_IDENT = {'init': sm1.IDENT_INIT, 'update': sm1.IDENT_UPDATE, 'stop': sm1.IDENT_STOP}


class StimulatorLink:
    """
    The serial link to a RehaStim: connection, handshake, updates, ack supervision, reconnect.

    ``state`` is a LinkState; ``faulted`` latches on any device or link error (StimulationError,
    negative ack, missing or corrupt acks in a row, a vanished port) with ``fault`` its text,
    until ``clear_fault``. Nothing is written while faulted except Stop and the keep-alive.
    """

    def __init__(self, config: LinkConfig, opener: Callable[[], Transport]) -> None:
        self.config = config
        self.counters = LinkCounters()
        self._opener = opener
        self._transport: Optional[Transport] = None
        self.state = LinkState.DISCONNECTED
        self.faulted = False
        self.fault = ''
        self.last_open_error = ''
        self._make_protocol()
        self._backoff_s = config.backoff_initial_s
        self._next_attempt_s = float('-inf')
        self._handshake_deadline_s = 0.0
        self._last_sent_s = float('-inf')
        self._consecutive_errors = 0
        self._ever_connected = False
        self._now = 0.0
        self.last_written: Optional[Tuple[List[int], List[int]]] = None

    def _make_protocol(self) -> None:
        self.protocol = make_protocol(self.config)
        # Pending acks: (Ident or kind, deadline, stale). Stale entries were sent before a fault
        # or a restart: their answers (a device that already stopped answers -3) are ignored.
        self._sm1_pending: Deque[Tuple[int, float, bool]] = collections.deque()
        self._sm2_pending: Dict[int, Tuple[str, float, bool]] = {}

    @property
    def connected(self) -> bool:
        """Whether the handshake is done and the port open."""
        return self.state in (LinkState.READY, LinkState.STIMULATING)

    # --- faults -------------------------------------------------------------------------------

    def _forget_pending(self) -> None:
        self._sm1_pending = collections.deque((i, d, True) for i, d, _ in self._sm1_pending)
        self._sm2_pending = {n: (k, d, True) for n, (k, d, _) in self._sm2_pending.items()}

    def _latch(self, text: str) -> None:
        if not self.faulted:
            self.faulted = True
            self.fault = text
        self._forget_pending()
        if self.state == LinkState.STIMULATING:
            self._send(self.protocol.stop(), self._now)
            if self.state == LinkState.STIMULATING:
                self.state = LinkState.READY

    def clear_fault(self) -> bool:
        """Clear the fault latch if the link is up; return whether it is clear."""
        if self.connected:
            self.faulted = False
            self.fault = ''
            self._consecutive_errors = 0
        return not self.faulted

    def _link_error(self, text: str) -> None:
        self._consecutive_errors += 1
        if self._consecutive_errors >= self.config.max_consecutive_errors:
            self._latch(f'{self._consecutive_errors} link errors in a row, last: {text}')

    def _lost(self, error: Exception) -> None:
        """Close the vanished port, latch the fault and retry with back-off."""
        if self._transport is not None:
            self._transport.close()
        self._transport = None
        self.state = LinkState.DISCONNECTED
        self._retry_later(self._now)
        if not self.faulted:
            self.faulted = True
            self.fault = f'serial port lost: {error}'

    # --- writing ------------------------------------------------------------------------------

    def _send(self, packets: List[Tuple[bytes, str]], now_s: float) -> bool:
        if self._transport is None:
            return False
        data = b''.join(p for p, _ in packets)
        try:
            self._transport.write(data)
        except OSError as error:
            self._lost(error)
            return False
        self._last_sent_s = now_s
        self.counters.packets_sent += len(packets)
        deadline = now_s + self.config.ack_timeout_s
        for packet, kind in packets:
            if kind == 'watchdog':
                continue
            if self.config.protocol == 'sciencemode1':
                self._sm1_pending.append((_SM1_IDENT[kind], deadline, False))
            else:
                self._sm2_pending[packet_number(packet)] = (kind, deadline, False)
        return True

    def start(self, width: Sequence[int], current: Sequence[int], now_s: float) -> bool:
        """Start the channel list with these values; False if not ready or faulted."""
        self._now = now_s
        if self.state != LinkState.READY or self.faulted:
            return False
        self._forget_pending()
        if self._send(self.protocol.start(width, current), now_s):
            self.state = LinkState.STIMULATING
            self.last_written = (list(width), list(current))
            return True
        return False

    def update(self, width: Sequence[int], current: Sequence[int], now_s: float) -> bool:
        """Write an update of the running channel list; False if not stimulating."""
        self._now = now_s
        if self.state != LinkState.STIMULATING or self.faulted:
            return False
        if self._send(self.protocol.update(width, current), now_s):
            self.last_written = (list(width), list(current))
            return True
        return False

    def stop(self, now_s: float) -> bool:
        """Write Stop at once if the channel list runs; return whether it was written."""
        self._now = now_s
        if self.state != LinkState.STIMULATING:
            return False
        written = self._send(self.protocol.stop(), now_s)
        if self.state == LinkState.STIMULATING:
            self.state = LinkState.READY
        self.last_written = None
        return written

    def idle(self, now_s: float) -> bool:
        """
        Write a packet that changes nothing while the channel list is not running.

        ScienceMode2: Watchdog (it also keeps the device's 1200 ms watchdog fed); ScienceMode1,
        which has no such packet: Stop, which the stopped device acknowledges and ignores.
        Nothing while stimulating (use ``update``) or while the port is closed.
        """
        self._now = now_s
        if not self.connected or self.state == LinkState.STIMULATING:
            return False
        return self._send(self.protocol.idle(), now_s)

    def close(self) -> None:
        """Stop (best effort) and close the port."""
        self.stop(self._now)
        if self._transport is not None:
            self._transport.close()
        self._transport = None
        self.state = LinkState.DISCONNECTED

    # --- reading and supervision --------------------------------------------------------------

    def poll(self, now_s: float) -> None:
        """Read and check replies, supervise acks, keep alive, (re)connect."""
        self._now = now_s
        if self._transport is None:
            if now_s >= self._next_attempt_s:
                self._open(now_s)
            return
        try:
            data = self._transport.read()
        except OSError as error:
            self._lost(error)
            return
        if data:
            if self.config.protocol == 'sciencemode1':
                self._sm1_replies(data, now_s)
            else:
                self._sm2_replies(data, now_s)
        if self._transport is None:
            return
        self._check_timeouts(now_s)
        if self.state == LinkState.CONNECTING and now_s > self._handshake_deadline_s:
            self._transport.close()
            self._transport = None
            self.state = LinkState.DISCONNECTED
            self.last_open_error = 'no handshake from the device'
            self._retry_later(now_s)
            return
        if (self.connected and self.config.protocol == 'sciencemode2'
                and now_s - self._last_sent_s >= self.config.keepalive_s):
            self._send(self.protocol.keepalive(), now_s)

    def _retry_later(self, now_s: float) -> None:
        self._next_attempt_s = now_s + self._backoff_s
        self._backoff_s = min(2.0 * self._backoff_s, self.config.backoff_max_s)

    def _open(self, now_s: float) -> None:
        try:
            self._transport = self._opener()
        except (OSError, ValueError, termios.error) as error:  # e.g. a pty whose master closed
            self.last_open_error = str(error)
            self._retry_later(now_s)
            return
        self._make_protocol()
        self.state = LinkState.CONNECTING
        self._handshake_deadline_s = now_s + self.config.handshake_timeout_s
        self._consecutive_errors = 0
        if self.config.protocol == 'sciencemode1':
            self._send(self.protocol.handshake(now_s), now_s)

    def _connected(self) -> None:
        self.state = LinkState.READY
        self._backoff_s = self.config.backoff_initial_s
        if self._ever_connected:
            self.counters.reconnects += 1
        self._ever_connected = True

    def _check_timeouts(self, now_s: float) -> None:
        while self._sm1_pending and self._sm1_pending[0][1] < now_s:
            _, _, stale = self._sm1_pending.popleft()
            if not stale:
                self.counters.missing_acks += 1
                self._link_error('missing ack')
        for number, (kind, deadline, stale) in list(self._sm2_pending.items()):
            if deadline < now_s:
                del self._sm2_pending[number]
                if not stale:
                    self.counters.missing_acks += 1
                    self._link_error(f'missing ack of {kind} (packet {number})')

    def _sm1_replies(self, data: bytes, now_s: float) -> None:
        parser = self.protocol.parser
        before = parser.corrupt_bytes
        replies = parser.feed(data)
        for _ in range(parser.corrupt_bytes - before):
            self.counters.crc_errors += 1
            if self._sm1_pending:
                self._sm1_pending.popleft()
            self._link_error('corrupt reply byte')
        for reply in replies:
            if not self._sm1_pending:
                self._link_error(f'unexpected reply 0x{(reply.ident << 6) | reply.ok:02x}')
                continue
            ident, _, stale = self._sm1_pending.popleft()
            if stale:
                continue
            if reply.ident != ident:
                self._link_error(f'reply for Ident {reply.ident}, expected {ident}')
            elif not reply.ok:
                self.counters.device_errors += 1
                if self.state == LinkState.CONNECTING:
                    self._link_error('device refused Stop')
                else:
                    self._latch(f'device refused command with Ident {ident} (error ack)')
            else:
                self._consecutive_errors = 0
                if self.state == LinkState.CONNECTING and ident == sm1.IDENT_STOP:
                    self._connected()

    def _sm2_replies(self, data: bytes, now_s: float) -> None:
        parser = self.protocol.parser
        before = parser.crc_errors + parser.framing_errors
        packets = parser.feed(data)
        for _ in range(parser.crc_errors + parser.framing_errors - before):
            self.counters.crc_errors += 1
            self._link_error('corrupt packet (CRC, length or framing)')
        for packet in packets:
            if packet.error:
                continue
            self._sm2_packet(packet, now_s)

    def _sm2_packet(self, packet: sm2.Packet, now_s: float) -> None:
        command = packet.command
        if command == sm2.INIT:
            if self.state == LinkState.STIMULATING:
                self.counters.device_errors += 1
                self._latch('device reset (Init while stimulating)')
                self.state = LinkState.READY
            self._send([(self.protocol.init_ack(), 'watchdog')], now_s)
            if self.state == LinkState.CONNECTING:
                self._connected()
            return
        if command == sm2.STIMULATION_ERROR:
            self.counters.device_errors += 1
            code = sm2.to_signed(packet.data[0]) if packet.data else 0
            self._latch(f'StimulationError: {_SM2_ERRORS.get(code, code)}')
            if self.state == LinkState.STIMULATING:
                self.state = LinkState.READY
            return
        if command == sm2.UNKNOWN_COMMAND:
            self.counters.device_errors += 1
            self._latch(f'device did not know command {packet.data.hex()}')
            return
        pending = self._sm2_pending.pop(packet.number, None)
        if pending is None or _SM2_ACK_OF.get(pending[0]) != command:
            self._link_error(f'unmatched ack {command} for packet {packet.number}')
            return
        if pending[2]:
            return
        result = sm2.to_signed(packet.data[0]) if packet.data else sm2.RESULT_TRANSFER_ERROR
        if result == sm2.RESULT_OK or (pending[0] == 'stop' and result == sm2.RESULT_WRONG_MODE):
            self._consecutive_errors = 0
        elif result in (sm2.RESULT_TRANSFER_ERROR, sm2.RESULT_BUSY):
            self._link_error(f'{pending[0]} answered {result}')
        else:
            self.counters.device_errors += 1
            self._latch(f'device answered {pending[0]} with result {result}')


def make_protocol(config: LinkConfig) -> 'ScienceMode1Protocol | ScienceMode2Protocol':
    """Return the protocol object of the configuration; raise on bad timing or protocol."""
    if config.protocol == 'sciencemode1':
        return ScienceMode1Protocol(config)
    if config.protocol == 'sciencemode2':
        return ScienceMode2Protocol(config)
    raise ValueError(f"unknown protocol '{config.protocol}'")


def packet_number(packet: bytes) -> int:
    """Return the (unstuffed) packet number of a ScienceMode2 packet we built."""
    byte = packet[5]
    return packet[6] ^ sm2.STUFF_KEY if byte == sm2.STUFF else byte


def open_serial(port: str, protocol: str) -> Callable[[], Transport]:
    """Return an opener of the serial port for ``StimulatorLink``."""
    def opener() -> Transport:
        return SerialTransport(port, protocol)
    return opener
