"""
Protocol-faithful emulations of the RehaStim 1 (ScienceMode1) and RehaStim 2 (ScienceMode2).

Pure classes, no ROS, no I/O: ``receive(data, now_s)`` takes the bytes the host wrote and returns
the device's immediate replies, ``poll(now_s)`` returns what the device sends on its own (Init
every 500 ms, the watchdog reset, late acks), and ``pop_deliveries()`` returns a ``Delivery`` for
every packet that changed what the device delivers (start, update, stop, error, reset). Device
behaviour is that of docs/protocols.md. Faults are injected through ``faults``, in both
directions: on the device's replies (dropped, late or corrupted) and on the host's commands
before the device reads them (the next commands of a kind lost, corrupted on the line, or
refused), and through ``stimulation_error`` (electrode, emergency switch, module).
"""

from dataclasses import dataclass
from typing import cast, List, Optional, Sequence, Tuple

from fes_common.contract import DEVICE_WATCHDOG_S, NUM_CHANNELS, SCIENCEMODE1, SCIENCEMODE2
from fes_stimulator import sciencemode1 as sm1
from fes_stimulator import sciencemode2 as sm2

COMMAND_KINDS = ('any', 'stop', 'update', 'zero_update', 'watchdog', 'init')
SM2_INIT_PERIOD_S = 0.5       # device Init every 500 ms until InitAck
# No valid packet for this long: stop, reset, Init again (the RehaStim 2 has a watchdog).
SM2_WATCHDOG_S = cast(float, DEVICE_WATCHDOG_S[SCIENCEMODE2])


@dataclass
class Delivery:
    """What the device delivers per channel after a packet it executed."""

    pulse_width_us: List[float]
    current_ma: List[float]
    pulses_per_period: List[int]
    frequency_hz: List[float]

    @staticmethod
    def off() -> 'Delivery':
        """Return the delivery of a stopped device."""
        return Delivery([0.0] * NUM_CHANNELS, [0.0] * NUM_CHANNELS, [0] * NUM_CHANNELS,
                        [0.0] * NUM_CHANNELS)


@dataclass
class Faults:
    """Faults to inject (changeable at any time)."""

    # device -> host
    drop_acks: bool = False       # answer nothing
    ack_delay_s: float = 0.0      # answer late
    corrupt_replies: bool = False  # flip a bit in every reply
    # host -> device: the next commands of ``command_kind`` (see COMMAND_KINDS; 'update' covers
    # zero updates too) are lost on the line, corrupted on it (a checksum or CRC error, answered
    # as the device answers one), or refused (not executed, answered negatively: ScienceMode2
    # result -8 busy, ScienceMode1 error ack). Each count goes down as commands are hit.
    command_kind: str = 'any'
    drop_commands: int = 0
    corrupt_commands: int = 0
    refuse_commands: int = 0

    def take(self, kind: str) -> str:
        """Return the fault for a host command of ``kind`` ('drop', 'corrupt', 'refuse', '')."""
        wanted = self.command_kind
        if not (wanted == 'any' or wanted == kind
                or (wanted == 'update' and kind == 'zero_update')):
            return ''
        for name in ('drop', 'corrupt', 'refuse'):
            count = getattr(self, f'{name}_commands')
            if count > 0:
                setattr(self, f'{name}_commands', count - 1)
                return name
        return ''


def channel_list_delivery(active: Sequence[int], pulses: Sequence[Tuple[int, int, int]],
                          period_ms: float, lf_mask: int, lf_factor: int) -> Delivery:
    """Return the delivery of a running channel list (active channel indices, in order)."""
    delivery = Delivery.off()
    base = 1000.0 / period_ms if period_ms > 0 else 0.0
    for channel, (mode, width, current) in zip(active, pulses):
        if width == 0 or current == 0:
            continue
        delivery.pulse_width_us[channel] = float(width)
        delivery.current_ma[channel] = float(current)
        delivery.pulses_per_period[channel] = mode + 1
        delivery.frequency_hz[channel] = base / (lf_factor + 1) if lf_mask >> channel & 1 \
            else base
    return delivery


@dataclass
class _Pending:
    due_s: float
    data: bytes


class _Device:
    """What both emulations share: fault-injected replies and the list of deliveries."""

    def __init__(self) -> None:
        self.faults = Faults()
        self.deliveries: List[Delivery] = []
        self.delivering = Delivery.off()
        self.commands_received = 0
        self.bad_commands = 0
        self.replies_dropped = 0
        self.watchdog_resets = 0      # ScienceMode2 only (ScienceMode1 has no watchdog)
        self.commands_dropped = 0
        self.commands_corrupted = 0
        self.commands_refused = 0
        self._late: List[_Pending] = []

    def _host_fault(self, kind: str) -> str:
        """Apply the injected host-side fault to a command of ``kind``; count it."""
        fault = self.faults.take(kind)
        if fault:
            name = {'drop': 'dropped', 'corrupt': 'corrupted', 'refuse': 'refused'}[fault]
            setattr(self, f'commands_{name}', getattr(self, f'commands_{name}') + 1)
        return fault

    def pop_deliveries(self) -> List[Delivery]:
        """Return and forget the deliveries since the last call."""
        deliveries, self.deliveries = self.deliveries, []
        return deliveries

    def _deliver(self, delivery: Delivery) -> None:
        self.delivering = delivery
        self.deliveries.append(delivery)

    def _reply(self, data: bytes, now_s: float) -> bytes:
        """Apply the injected faults to a reply; return what is sent now."""
        if self.faults.drop_acks:
            self.replies_dropped += 1
            return b''
        if self.faults.corrupt_replies:
            data = self._corrupt(data)
        if self.faults.ack_delay_s > 0.0:
            self._late.append(_Pending(now_s + self.faults.ack_delay_s, data))
            return b''
        return data

    @staticmethod
    def _corrupt(data: bytes) -> bytes:
        raise NotImplementedError

    def _due(self, now_s: float) -> bytes:
        due = [p for p in self._late if p.due_s <= now_s]
        self._late = [p for p in self._late if p.due_s > now_s]
        return b''.join(p.data for p in due)


class ScienceMode1Device(_Device):
    """
    An emulated RehaStim 1: one-byte acks, Ident and checksum checks, Init/Update/Stop.

    ScienceMode1 has no StimulationError packet and no watchdog; an injected stimulation error
    stops the output and answers every Update with an error ack until the next Init.
    """

    protocol = SCIENCEMODE1

    def __init__(self, now_s: float = 0.0) -> None:
        super().__init__()
        self.parser = sm1.CommandParser()
        self.initialised = False
        self.error_latched = False
        self._active: List[int] = []
        self._init: Tuple[int, int, int, int, int] = (0, 0, 0, 0, 0)

    @staticmethod
    def _corrupt(data: bytes) -> bytes:
        # Bits 5..1 of a reply are always 0: setting bit 1 makes it detectably corrupt.
        return bytes(b | 0x02 for b in data)

    def receive(self, data: bytes, now_s: float) -> bytes:
        """Execute the host's bytes; return the immediate replies."""
        out = bytearray()
        for command in self.parser.iter_feed(data):
            fault = self._host_fault(self._kind(command))
            if fault == 'drop':
                continue
            self.commands_received += 1
            ok = not fault and command.checksum_ok and self._execute(command)
            if not ok:
                self.bad_commands += 1
            out += self._reply(sm1.encode_ack(command.ident, ok), now_s)
        return bytes(out)

    @staticmethod
    def _kind(command: sm1.Command) -> str:
        if command.ident == sm1.IDENT_STOP:
            return 'stop'
        if command.ident == sm1.IDENT_INIT:
            return 'init'
        if command.ident == sm1.IDENT_UPDATE:
            zero = all(width == 0 for _, width, _ in command.fields)
            return 'zero_update' if zero else 'update'
        return 'single_pulse'

    def poll(self, now_s: float) -> bytes:
        """Return the late replies now due."""
        return self._due(now_s)

    def _execute(self, command: sm1.Command) -> bool:
        if command.ident == sm1.IDENT_STOP:
            self._deliver(Delivery.off())
            return True
        if command.ident == sm1.IDENT_INIT:
            n_factor, stim, lf, group, main = command.fields
            try:
                sm1.encode_init(n_factor, stim, lf, group, main)
            except sm1.ScienceMode1Error:
                return False
            self._init = command.fields
            self._active = sm1.channels_of_mask(stim)
            self.parser.update_channels = len(self._active)
            self.initialised = True
            self.error_latched = False
            return True
        if command.ident == sm1.IDENT_SINGLE_PULSE:
            channel, width, current = command.fields
            try:
                sm1.check_pulse(width, current)
            except sm1.ScienceMode1Error:
                return False
            return not self.error_latched
        return self._update(command.fields)

    def _update(self, pulses: Tuple[Tuple[int, int, int], ...]) -> bool:
        if not self.initialised or self.error_latched:
            return False
        n_factor, stim, lf, group, main = self._init
        try:
            for mode, width, current in pulses:
                sm1.check_pulse(width, current, mode)
            pulses_per_group = 1 + max((mode for mode, _, _ in pulses), default=0)
            sm1.check_timing(stim, group, main, pulses_per_group)
        except sm1.ScienceMode1Error:
            return False
        self._deliver(channel_list_delivery(self._active, pulses, sm1.main_period_ms(main),
                                            lf, n_factor))
        return True

    def stimulation_error(self, code: int, now_s: float) -> bytes:
        """Stop at once (electrode or emergency switch); refuse Updates until Init."""
        self.error_latched = True
        self._deliver(Delivery.off())
        return b''


class ScienceMode2Device(_Device):
    """An emulated RehaStim 2: Init until InitAck, 1200 ms watchdog, modes, acks, errors."""

    protocol = SCIENCEMODE2
    _ACKS = {sm2.GET_STIMULATION_MODE: sm2.GET_STIMULATION_MODE_ACK,
             sm2.INIT_CHANNEL_LIST_MODE: sm2.INIT_CHANNEL_LIST_MODE_ACK,
             sm2.START_CHANNEL_LIST_MODE: sm2.START_CHANNEL_LIST_MODE_ACK,
             sm2.STOP_CHANNEL_LIST_MODE: sm2.STOP_CHANNEL_LIST_MODE_ACK,
             sm2.SINGLE_PULSE: sm2.SINGLE_PULSE_ACK}

    def __init__(self, now_s: float = 0.0) -> None:
        super().__init__()
        self.parser = sm2.PacketParser()
        self.mode = sm2.MODE_START
        self.linked = False
        self.single_pulses = 0
        self._number = 0
        self._last_init_s: Optional[float] = None
        self._last_valid_s = now_s
        self._config = (0, 0, 0, 0, 0)   # lf factor, active mask, lf mask, t2 code, t1 code

    @staticmethod
    def _corrupt(data: bytes) -> bytes:
        # Flip a bit of the byte before the stop byte: the CRC no longer matches.
        if len(data) < 3:
            return data
        out = bytearray(data)
        out[-2] ^= 0x02
        return bytes(out)

    def _unsolicited(self, command: int, payload: bytes) -> bytes:
        packet = sm2.encode_packet(self._number, command, payload)
        self._number = (self._number + 1) % 256
        return packet

    def poll(self, now_s: float) -> bytes:
        """Send Init every 500 ms until InitAck; reset after 1200 ms without a valid packet."""
        out = bytearray(self._due(now_s))
        if self.linked and now_s - self._last_valid_s > SM2_WATCHDOG_S:
            self.watchdog_resets += 1
            self._reset()
        if not self.linked and (self._last_init_s is None
                                or now_s - self._last_init_s >= SM2_INIT_PERIOD_S):
            self._last_init_s = now_s
            out += self._unsolicited(sm2.INIT, bytes([sm2.PROTOCOL_VERSION]))
        return bytes(out)

    def _reset(self) -> None:
        if self.mode == sm2.MODE_STARTED:
            self._deliver(Delivery.off())
        self.mode = sm2.MODE_START
        self.linked = False
        self._last_init_s = None

    def receive(self, data: bytes, now_s: float) -> bytes:
        """Execute the host's packets; return the immediate replies."""
        out = bytearray()
        for packet in self.parser.feed(data):
            fault = self._host_fault(self._kind(packet))
            if fault == 'drop':
                continue
            self.commands_received += 1
            if packet.error or fault == 'corrupt':
                self.bad_commands += 1
                if packet.command in self._ACKS:
                    out += self._reply(sm2.encode_ack(packet.number, self._ACKS[packet.command],
                                                      sm2.RESULT_TRANSFER_ERROR), now_s)
                continue
            self._last_valid_s = now_s
            if fault == 'refuse':
                self.bad_commands += 1
                if packet.command in self._ACKS:
                    out += self._reply(sm2.encode_ack(packet.number, self._ACKS[packet.command],
                                                      sm2.RESULT_BUSY), now_s)
                continue
            reply = self._execute(packet)
            if reply:
                out += self._reply(reply, now_s)
        return bytes(out)

    @staticmethod
    def _kind(packet: sm2.Packet) -> str:
        command = packet.command
        if command == sm2.STOP_CHANNEL_LIST_MODE:
            return 'stop'
        if command == sm2.WATCHDOG:
            return 'watchdog'
        if command == sm2.INIT_CHANNEL_LIST_MODE:
            return 'init'
        if command == sm2.START_CHANNEL_LIST_MODE:
            zero = len(packet.data) % 4 == 0 and all(
                packet.data[i + 1] == 0 and packet.data[i + 2] == 0
                for i in range(0, len(packet.data), 4))
            return 'zero_update' if zero else 'update'
        return 'other'

    def _execute(self, packet: sm2.Packet) -> bytes:
        command = packet.command
        if command == sm2.INIT_ACK:
            self.linked = True
            return b''
        if command == sm2.WATCHDOG:
            self._deliver(self.delivering)   # executed: delivery unchanged (lockstep answer)
            return b''
        if command == sm2.GET_STIMULATION_MODE:
            return sm2.encode_get_stimulation_mode_ack(packet.number, sm2.RESULT_OK, self.mode)
        if command not in self._ACKS:
            self.bad_commands += 1
            return sm2.encode_unknown_command(packet.number, command)
        handler = {sm2.INIT_CHANNEL_LIST_MODE: self._init_channel_list,
                   sm2.START_CHANNEL_LIST_MODE: self._start_channel_list,
                   sm2.STOP_CHANNEL_LIST_MODE: self._stop_channel_list,
                   sm2.SINGLE_PULSE: self._single_pulse}[command]
        result = handler(packet.data)
        if result != sm2.RESULT_OK:
            self.bad_commands += 1
        return sm2.encode_ack(packet.number, self._ACKS[command], result)

    def _init_channel_list(self, data: bytes) -> int:
        if self.mode != sm2.MODE_START:
            return sm2.RESULT_WRONG_MODE
        if len(data) != 7:
            return sm2.RESULT_PARAMETER_ERROR
        lf_factor, active, lf_mask, t2_code, t1_msb, t1_lsb, execution = data
        t1_code = (t1_msb << 8) | t1_lsb
        try:
            sm2.encode_init_channel_list_mode(0, lf_factor, active, lf_mask, t2_code, t1_code,
                                              channel_execution=execution)
        except sm2.ScienceMode2Error:
            return sm2.RESULT_PARAMETER_ERROR
        self._config = (lf_factor, active, lf_mask, t2_code, t1_code)
        self.mode = sm2.MODE_INITIALIZED
        return sm2.RESULT_OK

    def _start_channel_list(self, data: bytes) -> int:
        if self.mode not in (sm2.MODE_INITIALIZED, sm2.MODE_STARTED):
            return sm2.RESULT_WRONG_MODE
        lf_factor, active, lf_mask, t2_code, t1_code = self._config
        channels = [c for c in range(NUM_CHANNELS) if active >> c & 1]
        if len(data) != 4 * len(channels):
            return sm2.RESULT_PARAMETER_ERROR
        pulses = sm2.decode_pulses(data)
        try:
            for mode, width, current in pulses:
                sm2.check_pulse(mode, width, current)
            pulses_per_group = 1 + max((mode for mode, _, _ in pulses), default=0)
            sm2.check_timing(t2_code, t1_code, pulses_per_group)
        except sm2.ScienceMode2Error:
            return sm2.RESULT_PARAMETER_ERROR
        self.mode = sm2.MODE_STARTED
        self._deliver(channel_list_delivery(channels, pulses, sm2.t1_ms(t1_code), lf_mask,
                                            lf_factor))
        return sm2.RESULT_OK

    def _stop_channel_list(self, data: bytes) -> int:
        if self.mode == sm2.MODE_START:
            return sm2.RESULT_WRONG_MODE
        if self.mode == sm2.MODE_STARTED:
            self._deliver(Delivery.off())
        self.mode = sm2.MODE_START
        return sm2.RESULT_OK

    def _single_pulse(self, data: bytes) -> int:
        if self.mode != sm2.MODE_START:
            return sm2.RESULT_WRONG_MODE
        if len(data) != 4:
            return sm2.RESULT_PARAMETER_ERROR
        try:
            sm2.encode_single_pulse(0, data[0], (data[1] << 8) | data[2], data[3])
        except sm2.ScienceMode2Error:
            return sm2.RESULT_PARAMETER_ERROR
        self.single_pulses += 1
        return sm2.RESULT_OK

    def stimulation_error(self, code: int, now_s: float) -> bytes:
        """Stop, return to start mode and send StimulationError (code -1, -2 or -3)."""
        if self.mode == sm2.MODE_STARTED:
            self._deliver(Delivery.off())
        self.mode = sm2.MODE_START
        return self._reply(self._unsolicited(sm2.STIMULATION_ERROR,
                                             bytes([sm2.signed_byte(code)])), now_s)


DEVICES = {SCIENCEMODE1: ScienceMode1Device, SCIENCEMODE2: ScienceMode2Device}


def make_device(protocol: str, now_s: float = 0.0) -> _Device:
    """Return an emulated device of the given protocol."""
    try:
        return DEVICES[protocol](now_s)
    except KeyError:
        raise ValueError(f"unknown protocol '{protocol}': use one of {sorted(DEVICES)}")
