"""
The host side of the serial link, protocol-agnostic: connection, what the device confirmed, repair.

``StimulatorLink`` is plain Python and does no waiting: every method takes the time and returns
at once; ``poll(now_s)`` reads what arrived, lets the protocol object match it, repairs what the
device did not confirm, sends the keep-alive and reconnects with exponential back-off.

Device truth. The link keeps what it wants the device to do (``desired``: stopped, or the
channel list running with given values) apart from what the device confirmed (``device``): the
output of the newest packet the device answered as executed. ``device.confirmed`` is false while
a packet that may change the output is unanswered, or went missing, after that one: the device
then delivers either the confirmed output or that of such a packet. Whatever the device has not
confirmed is repaired: a Stop is written again every ``stop_retry_s`` until answered (and, on
ScienceMode2, no keep-alive goes out meanwhile, so if the line is really broken the device's own
watchdog stops it; and a Stop the device refuses ``max_consecutive_errors`` times is not written
again for longer than that watchdog period, since each refused one feeds it); an update
answered negatively or not at all is written again at once (on
ScienceMode1 as soon as the previous Update is answered). ``max_consecutive_errors`` failures in
a row latch a FAULT, which stops the channel list (a Stop, repaired in the same way); a Stop that
cannot get through latches a FAULT saying so. When nothing was written for ``keepalive_s`` the
output is written again while stimulating (both protocols), a Watchdog (ScienceMode2) when
stopped.
"""

from dataclasses import dataclass
import enum
import termios
from typing import Callable, List, Optional, Sequence

from fes_common.backoff import Backoff
from fes_stimulator.protocols import (Answer, DeviceEvent, LineError, make_protocol, Missing,
                                      Output, Sent, STOPPED)
from fes_stimulator.transport import Transport


class LinkState(enum.IntEnum):
    """Link states; the values are those of fes_msgs/StimulatorState DEVICE_*."""

    DISCONNECTED = 0
    CONNECTING = 1
    READY = 2          # linked, channel list not running (or being stopped)
    STIMULATING = 3    # channel list started by the host


@dataclass(frozen=True)
class LinkConfig:
    """What the link needs to know besides the port."""

    protocol: str
    active_channels: Sequence[int]        # 0-based channels in the channel list
    frequency_hz: float = 20.0
    ack_timeout_s: float = 0.2            # SM2 maximum response time is 100 ms
    max_consecutive_errors: int = 3       # missing/refused/corrupt answers in a row -> fault
    keepalive_s: float = 0.3              # SM2: a valid packet well inside the 1200 ms watchdog
    stop_retry_s: float = 0.1             # an unconfirmed Stop is written again this often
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
        self.resends = 0


@dataclass(frozen=True)
class DeviceView:
    """What the device confirmed it delivers."""

    known: bool          # False until the device answered anything since the port opened
    output: Output       # the output of the newest packet the device executed
    confirmed: bool      # no packet that may change ``output`` is unanswered or missing
    unanswered: int      # packets that change the output and wait for their answer


class StimulatorLink:
    """
    The serial link to a RehaStim: connection, handshake, output, ack supervision, repair.

    ``state`` is a LinkState; ``faulted`` latches on any device or link error (StimulationError,
    refusal, missing or corrupt answers in a row, a Stop that does not get through, a vanished
    port) with ``fault`` its text, until ``clear_fault``. Nothing but Stop and the keep-alive is
    written while faulted.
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
        self.protocol = make_protocol(config.protocol, config.active_channels,
                                      config.frequency_hz)
        self._backoff = Backoff(config.backoff_initial_s, config.backoff_max_s)
        self._next_attempt_s = float('-inf')
        self._handshake_deadline_s = 0.0
        self._last_sent_s = float('-inf')
        self._last_stop_s = float('-inf')
        self._consecutive_errors = 0
        self._ever_connected = False
        self._now = 0.0
        self._seq = 0
        self._forget_device()

    def _forget_device(self) -> None:
        """Nothing is known of the device (a port just opened or lost)."""
        self.desired: Optional[Output] = None
        self._desired_seq = -1         # newest packet carrying ``desired``
        self._held_back = False        # ``desired`` waits for the protocol to allow a packet
        self._known = False
        self._confirmed_output = STOPPED
        self._confirmed_seq = -1
        self._missing_seq = -1         # newest output packet that went unanswered
        self._stop_failures = 0        # Stops missing or refused since the last confirmed one
        self._stop_refusals = 0        # of which answered negatively (the device heard them)
        self._quiet_until_s = float('-inf')   # nothing is written before this
        self._view_key: Optional[tuple] = None
        self._view: Optional[DeviceView] = None

    @property
    def connected(self) -> bool:
        """Whether the handshake is done and the port open."""
        return self.state in (LinkState.READY, LinkState.STIMULATING)

    def fileno(self) -> Optional[int]:
        """Return the port's file descriptor, if it is open and has one."""
        fileno = getattr(self._transport, 'fileno', None)
        return fileno() if fileno is not None else None

    # --- what the device confirmed -------------------------------------------------------------

    @property
    def device(self) -> DeviceView:
        """Return what the device confirmed it delivers."""
        # Recomputed only when something it depends on changed (it is asked many times a poll).
        key = (self._seq, self._confirmed_seq, self._confirmed_output, self._missing_seq,
               self._known, len(self.protocol.waiting), id(self.protocol))
        view = self._view
        if view is None or self._view_key != key:
            waiting = [s for s in self.protocol.waiting
                       if s.output is not None and s.seq > self._confirmed_seq]
            unresolved = max([s.seq for s in waiting] + [self._missing_seq])
            view = self._view = DeviceView(self._known, self._confirmed_output,
                                           self._known and unresolved <= self._confirmed_seq,
                                           len(waiting))
            self._view_key = key
        return view

    def _device_does(self, output: Output) -> bool:
        view = self.device
        return view.confirmed and view.output == output

    def _confirm(self, sent: Sent) -> None:
        if sent.output is not None and sent.seq > self._confirmed_seq:
            self._confirmed_output = sent.output
            self._confirmed_seq = sent.seq
            self._known = True
        if self._confirmed_output == STOPPED:
            self._stop_failures = 0
            self._stop_refusals = 0

    def _device_stopped_itself(self) -> None:
        """
        Record that the device stopped on its own (reset, StimulationError).

        Packets still waiting for their answer stay unresolved: the device may have read them
        after it stopped (a device that takes commands before its InitAck can be started again
        by them), and an Init on the line may be a stale one, from a device that runs: so a
        Stop in flight, too, is confirmed only by its own answer (-3 from a device that did
        reset), and written again if it is lost.
        """
        waiting = [s.seq for s in self.protocol.waiting if s.output is not None]
        self._confirmed_output = STOPPED
        self._confirmed_seq = max(self._confirmed_seq, min(waiting) - 1 if waiting else self._seq)
        self._known = True

    # --- faults -------------------------------------------------------------------------------

    def _latch(self, text: str) -> None:
        if not self.faulted:
            self.faulted = True
            self.fault = text
        self.protocol.forget()
        if self.desired is not None and self.desired.running:
            self._stop_now(self._now)

    def clear_fault(self) -> bool:
        """Clear the fault latch if the link is up; return whether it is clear."""
        if self.connected:
            self.faulted = False
            self.fault = ''
            self._consecutive_errors = 0
        return not self.faulted

    def latch_fault(self, text: str) -> None:
        """Latch a fault found outside the link (it stops the channel list)."""
        self._latch(text)

    def _link_error(self, text: str) -> None:
        self._consecutive_errors += 1
        # While connecting, the handshake timeout deals with a device that does not answer.
        if self.state != LinkState.CONNECTING and \
                self._consecutive_errors >= self.config.max_consecutive_errors:
            self._latch(f'{self._consecutive_errors} link errors in a row, last: {text}')

    def _stop_failed(self, text: str) -> None:
        """Count a Stop unanswered or refused (it is written again); too many latch a FAULT."""
        if self.state == LinkState.CONNECTING:
            return
        self._stop_failures += 1
        if self._stop_failures != self.config.max_consecutive_errors:
            return
        message = (f'Stop not confirmed by the device after {self._stop_failures} attempts, '
                   f'last: {text}')
        if not self.faulted:
            self.faulted = True
            self.fault = message
        else:
            self.fault += f'; {message}'

    def _stop_refused(self) -> None:
        """
        Go silent once the device refused Stop ``max_consecutive_errors`` times (ScienceMode2).

        A refused Stop is a valid packet, so retrying it would feed the very watchdog that can
        still stop the device: nothing is written for longer than the watchdog period instead.
        """
        self._stop_refusals += 1
        watchdog_s = self.protocol.watchdog_s
        if watchdog_s is None or self._stop_refusals < self.config.max_consecutive_errors:
            return
        self._stop_refusals = 0
        self._quiet_until_s = self._now + watchdog_s + self.config.keepalive_s
        self.fault += '; silent so that the watchdog of the device stops it'

    def _lost(self, error: Exception) -> None:
        """Close the vanished port, latch the fault and retry with back-off."""
        if self._transport is not None:
            self._transport.close()
        self._transport = None
        self.state = LinkState.DISCONNECTED
        self._retry_later(self._now)
        self.protocol.waiting.clear()
        self._forget_device()
        if not self.faulted:
            self.faulted = True
            self.fault = f'serial port lost: {error}'

    # --- writing ------------------------------------------------------------------------------

    def _write(self, data: bytes, now_s: float) -> bool:
        if self._transport is None or now_s < self._quiet_until_s:
            return False
        try:
            self._transport.write(data)
        except OSError as error:
            self._lost(error)
            return False
        self._last_sent_s = now_s
        self.counters.packets_sent += 1
        return True

    def _send(self, kind: str, output: Optional[Output], now_s: float) -> bool:
        """Write one packet that the device answers, and wait for its answer."""
        data, key = self.protocol.encode(kind, output)
        self._seq += 1
        sent = Sent(kind, output, self._seq, now_s + self.config.ack_timeout_s, key)
        if not self._write(data, now_s):
            return False
        self.protocol.register(sent)
        if kind == 'stop':
            self._last_stop_s = now_s
        if output is not None and output == self.desired:
            self._desired_seq = sent.seq
        return True

    def _send_desired(self, now_s: float) -> bool:
        """Write ``desired`` now if the protocol allows it, else hold it back until it does."""
        desired = self.desired
        if desired is None:
            return False      # nothing asked of the device yet
        kind = 'update' if desired.running else 'stop'
        if not self.protocol.can_write(kind):
            self._held_back = True
            return False
        self._held_back = False
        return self._send(kind, desired, now_s)

    def _stop_now(self, now_s: float) -> bool:
        self.desired = STOPPED
        self._held_back = False
        if self.state == LinkState.STIMULATING:
            self.state = LinkState.READY
        return self._send('stop', STOPPED, now_s)

    def start(self, width: Sequence[int], current: Sequence[int], now_s: float) -> bool:
        """Start the channel list with these values; False if not ready or faulted."""
        self._now = now_s
        if self.state != LinkState.READY or self.faulted:
            return False
        self.protocol.forget()
        if not self._send('init', None, now_s):
            return False
        self.state = LinkState.STIMULATING
        self.desired = Output.of(width, current)
        self._stop_failures = 0
        self._send_desired(now_s)
        return self._transport is not None

    def update(self, width: Sequence[float], current: Sequence[float], now_s: float,
               answer: bool = True) -> bool:
        """
        Make the running channel list deliver these values; False if not stimulating.

        With ``answer`` (a command to answer) a packet is written even if nothing changed;
        otherwise only a change is written. On ScienceMode1 it may be held back until the
        previous Update is answered, and then written by ``poll``.
        """
        self._now = now_s
        if self.state != LinkState.STIMULATING or self.faulted:
            return False
        output = Output.of(width, current)
        if output == self.desired and not answer:
            return True
        self.desired = output
        self._send_desired(now_s)
        return True

    def stop(self, now_s: float) -> bool:
        """Stop the channel list: Stop written now, and again until the device confirms it."""
        self._now = now_s
        if self._transport is None or self.state == LinkState.DISCONNECTED:
            return False
        return self._stop_now(now_s)

    def idle(self, now_s: float) -> bool:
        """
        Write one packet that changes nothing while the channel list is not running.

        While a Stop is unconfirmed that packet is the Stop again; otherwise ScienceMode2's
        Watchdog (which also feeds the device's 1200 ms watchdog) and ScienceMode1's Stop
        (acknowledged and ignored by a stopped device). Nothing while stimulating (use
        ``update``) or before the handshake.
        """
        self._now = now_s
        if not self.connected or self.state == LinkState.STIMULATING:
            return False
        kind = self.protocol.idle_kind()
        if kind == 'stop' or not self._device_does(STOPPED):
            return self._stop_now(now_s)
        keepalive = self.protocol.keepalive()
        if keepalive is None:
            return self._stop_now(now_s)
        return self._write(keepalive, now_s)

    def close(self) -> None:
        """Stop (best effort) and close the port."""
        self.stop(self._now)
        if self._transport is not None:
            self._transport.close()
        self._transport = None
        self.state = LinkState.DISCONNECTED

    # --- reading and supervision --------------------------------------------------------------

    def poll(self, now_s: float) -> None:
        """Read and check replies, supervise answers, repair, keep alive, (re)connect."""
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
            for event in self.protocol.feed(data, now_s):
                self._handle(event, now_s)
        for event in self.protocol.expire(now_s):
            self._handle(event, now_s)
        if self._transport is None:
            return
        if self.state == LinkState.CONNECTING and now_s > self._handshake_deadline_s:
            self._transport.close()
            self._transport = None
            self.state = LinkState.DISCONNECTED
            self.protocol.waiting.clear()
            self._forget_device()
            self.last_open_error = 'no handshake from the device'
            self._retry_later(now_s)
            return
        self._repair(now_s)
        if self.connected and now_s - self._last_sent_s >= self.config.keepalive_s:
            self._keep_alive(now_s)

    def _repair(self, now_s: float) -> None:
        """Write again what the device has not confirmed (see the module docstring)."""
        if self.desired is None or self._transport is None or self._device_does(self.desired):
            return
        if self.desired == STOPPED:
            if now_s - self._last_stop_s >= self.config.stop_retry_s:
                self.counters.resends += 1
                self._send('stop', STOPPED, now_s)
            return
        if self._held_back:
            self._send_desired(now_s)
        elif not self.protocol.is_waiting(self._desired_seq) and \
                self._confirmed_seq < self._desired_seq:
            # The packet carrying ``desired`` was refused or went missing: write it again.
            if self._send_desired(now_s):
                self.counters.resends += 1

    def _keep_alive(self, now_s: float) -> None:
        """
        Nothing written for ``keepalive_s``: write the output again, or a ScienceMode2 Watchdog.

        While stimulating the keep-alive is the output itself (both protocols): it feeds the
        ScienceMode2 watchdog, and it puts right within ``keepalive_s`` an output the device does
        not have although an answer said so (a ScienceMode1 answer later than the ack timeout
        taken for the next packet's, that packet lost). While stopped: a Watchdog (ScienceMode2
        only), but none while a Stop is unconfirmed.
        """
        desired = self.desired
        if (self.state == LinkState.STIMULATING and not self.faulted and desired is not None
                and desired.running):
            if self.protocol.can_write('update'):
                self._send('update', desired, now_s)
        elif self.protocol.has_keepalive and self._device_does(STOPPED):
            keepalive = self.protocol.keepalive()
            if keepalive is not None:
                self._write(keepalive, now_s)

    def _handle(self, event: object, now_s: float) -> None:
        if isinstance(event, Answer):
            self._answer(event)
        elif isinstance(event, Missing):
            sent = event.sent
            if sent.output is not None:     # the device may or may not have executed it
                self._missing_seq = max(self._missing_seq, sent.seq)
            if not sent.stale:
                self.counters.missing_acks += 1
            if sent.kind == 'stop':
                self._stop_failed('missing ack of stop')
            elif not sent.stale:
                self._link_error(f'missing ack of {sent.kind}')
        elif isinstance(event, LineError):
            if event.corrupt:
                self.counters.crc_errors += 1
            self._link_error(event.text)
        elif isinstance(event, DeviceEvent):
            self._device_event(event, now_s)

    def _answer(self, answer: Answer) -> None:
        sent = answer.sent
        if answer.ok:
            self._confirm(sent)
            if not sent.stale:
                self._consecutive_errors = 0
            if self.state == LinkState.CONNECTING and answer.linked:
                self._connected()
            return
        if sent.kind == 'stop':
            if answer.fatal and not sent.stale:
                self.counters.device_errors += 1
            self._stop_failed(answer.detail)
            self._stop_refused()
            return
        if sent.stale:
            return            # e.g. -3 from a device that stopped on its own meanwhile
        if self.state == LinkState.CONNECTING or not answer.fatal:
            self._link_error(answer.detail)
        else:
            self.counters.device_errors += 1
            self._latch(answer.detail)

    def _device_event(self, event: DeviceEvent, now_s: float) -> None:
        if event.kind == 'init':
            self._quiet_until_s = float('-inf')     # a device that reset is stopped: answer it
            # Recorded before the latch writes its Stop, so that Stop is judged on its own: an
            # Init that was no reset (a stale or duplicated one) leaves the device running.
            self._device_stopped_itself()
            if self.state == LinkState.STIMULATING:
                self.counters.device_errors += 1
                self._latch('device reset (Init while stimulating)')
            self._write(self.protocol.init_ack(), now_s)
            if self.state == LinkState.CONNECTING:
                self._connected()
            return
        self.counters.device_errors += 1
        if event.kind == 'error':
            self._device_stopped_itself()
        self._latch(event.text)

    def _retry_later(self, now_s: float) -> None:
        self._next_attempt_s = now_s + self._backoff.next_delay()

    def _open(self, now_s: float) -> None:
        try:
            self._transport = self._opener()
        except (OSError, ValueError, termios.error) as error:  # e.g. a pty whose master closed
            self.last_open_error = str(error)
            self._retry_later(now_s)
            return
        self.protocol = make_protocol(self.config.protocol, self.config.active_channels,
                                      self.config.frequency_hz)
        self.state = LinkState.CONNECTING
        self._handshake_deadline_s = now_s + self.config.handshake_timeout_s
        self._consecutive_errors = 0
        self._forget_device()
        # Whatever a previous process left the device doing, stop it first; on ScienceMode1
        # the answer to this Stop is also the handshake.
        self._stop_now(now_s)

    def _connected(self) -> None:
        self.state = LinkState.READY
        self._consecutive_errors = 0
        self._backoff.reset()
        if self._ever_connected:
            self.counters.reconnects += 1
        self._ever_connected = True

    @property
    def waiting(self) -> List[Sent]:
        """Return the packets waiting for their answer (for tests and reports)."""
        return list(self.protocol.waiting)
