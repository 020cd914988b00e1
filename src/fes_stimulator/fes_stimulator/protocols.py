"""
The two RehaStim protocols as the link sees them: packets, answers and their bookkeeping.

Plain Python, no I/O. Each protocol object encodes the packets the link asks for, keeps the
packets still waiting for an answer, matches the device's replies to them and reports what it
learnt as events (``Answer``, ``Missing``, ``LineError``, ``DeviceEvent``). What an answer
proves is decided here, per protocol (docs/protocols.md, "What the stimulator counts as
confirmed"):

- ScienceMode1 answers every command with one byte: the Ident of the command (Init, Update,
  Stop, Single pulse) and an OK bit, but no packet number. Replies come in order, so a reply
  belongs to the oldest waiting packet of its Ident, and older waiting packets of other Idents
  will never be answered (missing). Two Updates waiting at once could not be told apart, so
  at most one Update waits at a time (the link holds the next one back until then). Stops may
  wait together: any Stop answered after the last Update means the device has stopped.
- ScienceMode2 echoes the packet number in an Ack carrying a signed result byte: 0 executed;
  -1 (transfer error) and -8 (busy) not executed, worth sending again; -2 and -3 refused for
  good (a fault), except that -3 to a Stop means the device was already stopped. Up to
  ``MAX_WAITING_SM2`` packets wait at once (numbers wrap at 256). The device's own Init (after
  power-up or a watchdog reset), StimulationError and UnknownCommand are device events.
"""

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple, Union

from fes_common.contract import NUM_CHANNELS, SCIENCEMODE1, SCIENCEMODE2
from fes_stimulator import sciencemode1 as sm1
from fes_stimulator import sciencemode2 as sm2

MAX_WAITING_SM2 = 128


@dataclass(frozen=True)
class Output:
    """What the device delivers: the channel list running with these values, or stopped."""

    running: bool
    width: Tuple[int, ...] = (0,) * NUM_CHANNELS     # us per channel
    current: Tuple[int, ...] = (0,) * NUM_CHANNELS   # mA per channel

    @staticmethod
    def of(width: Sequence[float], current: Sequence[float]) -> 'Output':
        """Return a running channel list with these (whole) values."""
        return Output(True, tuple(map(int, width)), tuple(map(int, current)))

    @property
    def active(self) -> bool:
        """Whether any channel delivers pulses."""
        return self.running and any(w > 0 and c > 0 for w, c in zip(self.width, self.current))


STOPPED = Output(False)


@dataclass
class Sent:
    """A packet written to the device that waits for its answer."""

    kind: str                 # 'init', 'update', 'stop'
    output: Optional[Output]  # what the device delivers once it executed it (None: unchanged)
    seq: int                  # order of writing, over the link's life
    deadline_s: float         # no answer by then: missing
    key: int = 0              # ScienceMode2 packet number, ScienceMode1 Ident
    stale: bool = False       # written before a fault or a restart: its answer only resolves it


@dataclass
class Answer:
    """The device answered a packet: executed (``ok``), or not, and then maybe for good."""

    sent: Sent
    ok: bool
    fatal: bool = False
    detail: str = ''
    linked: bool = False      # the answer shows a device that is up and talking to us


@dataclass
class Missing:
    """A packet that will get no answer (timed out, or a later packet was answered first)."""

    sent: Sent


@dataclass
class LineError:
    """A corrupt, unexpected or unmatched reply."""

    text: str
    corrupt: bool = False


@dataclass
class DeviceEvent:
    """Something the device said on its own: 'init' (reset), 'error', 'unknown'."""

    kind: str
    text: str


Event = Union[Answer, Missing, LineError, DeviceEvent]

_SM1_IDENT = {'init': sm1.IDENT_INIT, 'update': sm1.IDENT_UPDATE, 'stop': sm1.IDENT_STOP}
_SM2_ACK_OF = {'init': sm2.INIT_CHANNEL_LIST_MODE_ACK, 'update': sm2.START_CHANNEL_LIST_MODE_ACK,
               'stop': sm2.STOP_CHANNEL_LIST_MODE_ACK}
_SM2_ERRORS = {sm2.ERROR_EMERGENCY_SWITCH: 'emergency switch activated or not connected',
               sm2.ERROR_ELECTRODE: 'electrode error',
               sm2.ERROR_MODULE: 'stimulation module error'}


class _Protocol:
    """What both protocols share: the channels, and the packets waiting for an answer."""

    name = ''
    has_keepalive = False
    watchdog_s: Optional[float] = None   # the device's own: silent this long, it stops

    def __init__(self, active_channels: Sequence[int]) -> None:
        self.channels = sorted(active_channels)
        self.waiting: List[Sent] = []   # in writing order

    def pulses(self, output: Optional[Output]) -> List[Tuple[int, int, int]]:
        """Return (mode, width, current) of the active channels, in channel order."""
        if output is None:
            raise ValueError(f'{self.name}: an update needs the output it sets')
        return [(0, output.width[c], output.current[c]) for c in self.channels]

    def init_ack(self) -> bytes:
        """Return the answer to the device's Init (only a device that sends Init has one)."""
        raise ValueError(f'{self.name} has no InitAck')

    def register(self, sent: Sent) -> None:
        """Remember a packet just written, until its answer."""
        self.waiting.append(sent)

    def is_waiting(self, seq: int) -> bool:
        """Whether the packet written as ``seq`` still waits for its answer."""
        return any(s.seq == seq for s in self.waiting)

    def forget(self) -> None:
        """Mark every waiting packet stale (after a fault or before a restart)."""
        for sent in self.waiting:
            sent.stale = True

    def expire(self, now_s: float) -> List[Missing]:
        """Return the packets whose answer is overdue, and stop waiting for them."""
        late = [s for s in self.waiting if s.deadline_s < now_s]
        if late:
            self.waiting = [s for s in self.waiting if s.deadline_s >= now_s]
        return [Missing(s) for s in late]


class ScienceMode1Protocol(_Protocol):
    """RehaStim 1: bit-packed commands, one-byte answers matched by Ident, in order."""

    name = SCIENCEMODE1

    def __init__(self, active_channels: Sequence[int], frequency_hz: float) -> None:
        super().__init__(active_channels)
        mask = sum(1 << c for c in self.channels)
        per_module = max(sum(1 for c in self.channels if c < 4),
                         sum(1 for c in self.channels if c >= 4))
        group_time = sm1.group_time_for_period(sm1.MODULE_CHANNEL_TIME_MS * per_module)
        main_time = sm1.main_time_for_period(1000.0 / frequency_hz)
        # Raises ScienceMode1Error now if the frequency and channel count do not fit.
        self._init = sm1.encode_init(0, mask, 0, group_time, main_time)

    def can_write(self, kind: str) -> bool:
        """At most one Update waits for its answer: two could not be told apart."""
        return kind != 'update' or not any(s.kind == 'update' for s in self.waiting)

    def encode(self, kind: str, output: Optional[Output]) -> Tuple[bytes, int]:
        """Return the packet of ``kind`` and the key of its answer (the Ident)."""
        if kind == 'init':
            return self._init, sm1.IDENT_INIT
        if kind == 'update':
            return sm1.encode_update(self.pulses(output)), sm1.IDENT_UPDATE
        if kind == 'stop':
            return sm1.encode_stop(), sm1.IDENT_STOP
        raise ValueError(f'ScienceMode1 has no {kind} packet')

    def keepalive(self) -> Optional[bytes]:
        """ScienceMode1 has no watchdog: nothing to keep alive."""
        return None

    def idle_kind(self) -> str:
        """Return the packet that changes nothing while stopped: Stop (answered, a no-op)."""
        return 'stop'

    def feed(self, data: bytes, now_s: float) -> List[Event]:
        """Match the reply bytes to the waiting packets."""
        events: List[Event] = []
        for byte in data:
            reply = sm1.decode_reply(byte)
            if reply is not None:
                events += self._match(reply)
                continue
            # A corrupt byte answered something, most likely the oldest waiting packet: whether
            # that one was executed is unknown.
            events.append(LineError('corrupt reply byte', corrupt=True))
            if self.waiting:
                events.append(Missing(self.waiting.pop(0)))
        return events

    def _match(self, reply: sm1.Reply) -> List[Event]:
        index = next((i for i, s in enumerate(self.waiting) if s.key == reply.ident), None)
        if index is None:
            return [LineError(f'unexpected reply 0x{(reply.ident << 6) | reply.ok:02x}')]
        events: List[Event] = [Missing(s) for s in self.waiting[:index]]
        del self.waiting[:index]
        last = 0
        if reply.ident == sm1.IDENT_STOP and reply.ok:
            # Stops written one after the other are alike: any of them answered means the
            # device stopped after the last of them was written, so the answer counts for the
            # last; the others stay waiting, stale, for their own answers (if they come).
            while last + 1 < len(self.waiting) and self.waiting[last + 1].kind == 'stop':
                last += 1
            for sent in self.waiting[:last]:
                sent.stale = True
        sent = self.waiting.pop(last)
        if reply.ok:
            events.append(Answer(sent, True, linked=True))
        else:
            events.append(Answer(sent, False, fatal=True,
                                 detail=f'device refused {sent.kind} (error ack)'))
        return events


class ScienceMode2Protocol(_Protocol):
    """RehaStim 2: framed packets with numbers, Acks with result bytes, Watchdog keep-alive."""

    name = SCIENCEMODE2
    has_keepalive = True
    watchdog_s = 1.2        # no valid packet for 1200 ms: stop (docs/protocols.md)

    def __init__(self, active_channels: Sequence[int], frequency_hz: float) -> None:
        super().__init__(active_channels)
        self._mask = sum(1 << c for c in self.channels)
        self._t1_code = sm2.t1_code_for_period(1000.0 / frequency_hz)
        # Raises ScienceMode2Error now if the frequency does not fit (t1 >= t2 = 8 ms).
        sm2.encode_init_channel_list_mode(0, 0, self._mask, 0, sm2.MIN_T2_CODE, self._t1_code)
        self._parser = sm2.PacketParser()
        self._number = 0

    def _next(self) -> int:
        number = self._number
        self._number = (self._number + 1) % 256
        return number

    def can_write(self, kind: str) -> bool:
        """Packet numbers wrap at 256: keep far fewer than that waiting."""
        return len(self.waiting) < MAX_WAITING_SM2

    def encode(self, kind: str, output: Optional[Output]) -> Tuple[bytes, int]:
        """Return the packet of ``kind`` and its packet number."""
        number = self._next()
        if kind == 'init':
            return sm2.encode_init_channel_list_mode(number, 0, self._mask, 0, sm2.MIN_T2_CODE,
                                                     self._t1_code), number
        if kind == 'update':
            return sm2.encode_start_channel_list_mode(number, self.pulses(output)), number
        if kind == 'stop':
            return sm2.encode_stop_channel_list_mode(number), number
        if kind == 'watchdog':
            return sm2.encode_watchdog(number), number
        raise ValueError(f'ScienceMode2 has no {kind} packet')

    def keepalive(self) -> Optional[bytes]:
        """Return a Watchdog packet (no answer)."""
        return self.encode('watchdog', None)[0]

    def init_ack(self) -> bytes:
        """Return the InitAck answering the device's Init."""
        return sm2.encode_init_ack(self._next(), sm2.RESULT_OK)

    def idle_kind(self) -> str:
        """Return the packet that changes nothing while stopped: Watchdog."""
        return 'watchdog'

    def feed(self, data: bytes, now_s: float) -> List[Event]:
        """Decode the device's packets and match the Acks to the waiting packets."""
        events: List[Event] = []
        before = self._parser.crc_errors + self._parser.framing_errors
        packets = self._parser.feed(data)
        for _ in range(self._parser.crc_errors + self._parser.framing_errors - before):
            events.append(LineError('corrupt packet (CRC, length or framing)', corrupt=True))
        for packet in packets:
            if not packet.error:
                events += self._packet(packet)
        return events

    def _packet(self, packet: sm2.Packet) -> List[Event]:
        command = packet.command
        if command == sm2.INIT:
            return [DeviceEvent('init', 'device Init')]
        if command == sm2.STIMULATION_ERROR:
            code = sm2.to_signed(packet.data[0]) if packet.data else 0
            return [DeviceEvent('error', f'StimulationError: {_SM2_ERRORS.get(code, code)}')]
        if command == sm2.UNKNOWN_COMMAND:
            return [DeviceEvent('unknown', f'device did not know command {packet.data.hex()}')]
        index = next((i for i, s in enumerate(self.waiting) if s.key == packet.number), None)
        if index is None or _SM2_ACK_OF.get(self.waiting[index].kind) != command:
            return [LineError(f'unmatched ack {command} for packet {packet.number}')]
        sent = self.waiting.pop(index)
        result = sm2.to_signed(packet.data[0]) if packet.data else sm2.RESULT_TRANSFER_ERROR
        if result == sm2.RESULT_OK:
            return [Answer(sent, True, linked=True)]
        if sent.kind == 'stop' and result == sm2.RESULT_WRONG_MODE:
            # Already stopped; maybe a device just powered up, which links only with its Init.
            return [Answer(sent, True, detail='already stopped')]
        if result in (sm2.RESULT_TRANSFER_ERROR, sm2.RESULT_BUSY):
            return [Answer(sent, False, detail=f'{sent.kind} answered {result}')]
        return [Answer(sent, False, fatal=True,
                       detail=f'device answered {sent.kind} with result {result}')]


def make_protocol(protocol: str, active_channels: Sequence[int],
                  frequency_hz: float) -> 'ScienceMode1Protocol | ScienceMode2Protocol':
    """Return the protocol object; raise on an unknown protocol or timing that does not fit."""
    if protocol == SCIENCEMODE1:
        return ScienceMode1Protocol(active_channels, frequency_hz)
    if protocol == SCIENCEMODE2:
        return ScienceMode2Protocol(active_channels, frequency_hz)
    raise ValueError(f"unknown protocol '{protocol}'")
