"""
The stimulator's device I/O process: it owns the serial port, and nothing in ROS can stall it.

``python -m fes_stimulator.guardian --fd N --node-pid P --config JSON`` is started by the
stimulator node (``guardian_client.GuardianProcess``), in a session of its own, without rclpy.
Over the socket ``N`` it takes line-delimited JSON messages from the node (``output``, ``arm``,
``stop``, ``hb``, ``close``) and answers with its status (``IoStatus``) on every change and at
least every ``STATUS_PERIOD_S``. It does, on the wall clock, every device-facing thing: serial
reads and writes, acks and their repair, the ScienceMode2 keep-alive (``link.StimulatorLink``),
and three guards that hold whatever the node does:

- the silence bound (``SilenceBound``): without a fresh command the output is held, then ramped
  to zero, within ``command_timeout_s + hold_s + ramp_down_s`` of wall time;
- the node stopped (SIGSTOP, a debugger: no message for ``heartbeat_timeout_s`` and the kernel
  says the process is stopped): the output ramps to zero over ``orphan_ramp_s``, then Stop and a
  FAULT until the node re-arms. A node that is merely late (a blocked executor, a DDS stall
  that holds the Python interpreter lock) is left to the silence bound;
- the node gone (its end of the socket closed: it exited or died): the same ramp, then Stop,
  then the port is closed once the device confirmed the Stop (or after ``linger_s``).

``Guardian`` is the logic, plain and clock-driven, so tests run it in-process on a simulated
time; ``serve`` is the loop around it.
"""

import argparse
from dataclasses import asdict, dataclass, field, replace
import json
import os
import select
import signal
import socket
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

from fes_common.contract import DEVICE_LIMITS, NUM_CHANNELS
from fes_stimulator.envelope import quantise
from fes_stimulator.link import LinkConfig, LinkState, StimulatorLink
from fes_stimulator.log_writer import BackgroundLog
from fes_stimulator.silence_bound import SilenceBound
from fes_stimulator.transport import open_serial

STATUS_PERIOD_S = 0.05     # the guardian's own heartbeat to the node
LOOP_PERIOD_S = 0.005      # the longest wait of the loop (ramps are written at this step)
STOPPED_CHECK_S = 0.05     # how often a quiet node's process state is read
# The node's longest message is an output of 16 values (about 200 bytes): a line longer than
# this is refused unread, so that no message can make the loop's work grow.
MAX_MESSAGE_BYTES = 4096
EXIT_STOP_UNCONFIRMED = 3  # exit code: finished without the device confirming its Stop
LOG_FLUSH_S = 0.5          # at exit, the longest wait for queued log lines to be written


@dataclass(frozen=True)
class GuardianConfig:
    """Everything the guardian needs, sent by the node as JSON."""

    link: LinkConfig
    port: str
    command_timeout_s: float
    hold_s: float
    ramp_down_s: float
    min_pulse_width_us: float
    heartbeat_timeout_s: float = 0.2
    orphan_ramp_s: float = 0.4
    linger_s: float = 5.0
    realtime_priority: int = 0    # SCHED_FIFO priority of the process (0: the normal scheduler)

    def to_json(self) -> str:
        """Return the configuration as JSON."""
        values = asdict(self)
        values['link']['active_channels'] = list(self.link.active_channels)
        return json.dumps(values)

    @staticmethod
    def from_json(text: str) -> 'GuardianConfig':
        """Parse ``to_json``'s output."""
        values = json.loads(text)
        values['link'] = LinkConfig(**values['link'])
        return GuardianConfig(**values)


@dataclass
class IoStatus:
    """What the guardian reports to the node (and the node on stim/state)."""

    link_state: int = int(LinkState.DISCONNECTED)
    faulted: bool = False
    fault: str = ''
    last_open_error: str = ''
    known: bool = False          # the device answered something since the port opened
    running: bool = False        # the device confirmed a running channel list
    width: List[int] = field(default_factory=lambda: [0] * NUM_CHANNELS)
    current: List[int] = field(default_factory=lambda: [0] * NUM_CHANNELS)
    confirmed: bool = False      # width/current are what the device delivers (nothing pending)
    unanswered: int = 0          # packets changing the output that wait for their answer
    limited: bool = False        # the wall-clock guards lower what the node asked for
    orphaned: str = ''           # why the guardian acts without the node, if it does
    arm_id: int = 0              # the last ``arm`` request taken
    node_seq: int = 0            # the last node message taken that may change the output
    bad_messages: int = 0        # node messages refused (malformed, or values off the device)
    t_s: float = 0.0             # when the guardian made this report (monotonic clock)
    longest_wait_s: float = 0.0  # the longest time between two turns of its loop (its stalls)
    longest_work_s: float = 0.0  # of which outside its select(): working, blocked or preempted
    scheduler: str = ''          # how it is scheduled ('normal', 'SCHED_FIFO 20', or why not)
    counters: Dict[str, int] = field(default_factory=dict)

    @property
    def connected(self) -> bool:
        """Whether the device link is up."""
        return self.link_state in (LinkState.READY, LinkState.STIMULATING)


def process_stopped(pid: int) -> bool:
    """Return whether process ``pid`` is stopped by a signal or a tracer (Linux /proc)."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            text = stat.read()
    except OSError:
        return False
    state = text[text.rfind(')') + 2:text.rfind(')') + 3]
    return state in ('T', 't')


# The node's messages: for each op, its fields and their types (``seq`` numbers the messages
# that may change the output; ``bool`` is not taken for a whole number).
MESSAGE_FIELDS: Dict[str, Dict[str, type]] = {
    'output': {'op': str, 'seq': int, 'w': list, 'c': list, 'fresh': bool, 'answer': bool},
    'arm': {'op': str, 'seq': int, 'id': int},
    'stop': {'op': str, 'seq': int},
    'close': {'op': str},
    'hb': {'op': str},
}
REQUIRED_FIELDS = {'output': ('w', 'c'), 'arm': ('id',)}


def _malformed(message: Dict) -> str:
    """Return why a node message is malformed (unknown op or field, a wrong type), or ''."""
    op = message.get('op')
    fields = MESSAGE_FIELDS.get(op) if isinstance(op, str) else None
    if fields is None:
        return 'unknown op'
    for key, value in message.items():
        kind = fields.get(key)
        if kind is None:
            return f'unknown field {key!r}'
        if type(value) is not kind:
            return f'{key!r} is not {kind.__name__}'
    missing = [key for key in REQUIRED_FIELDS.get(str(op), ()) if key not in message]
    return f'no {missing[0]!r}' if missing else ''


class Guardian:
    """The device-facing logic of the guardian process (see the module docstring)."""

    def __init__(self, config: GuardianConfig, link: StimulatorLink,
                 node_stopped: Callable[[], bool] = lambda: False,
                 log: Callable[[str], None] = lambda text: None,
                 log_dropped: Callable[[], int] = lambda: 0) -> None:
        self.config = config
        self.link = link
        self.bound = SilenceBound(config.command_timeout_s, config.hold_s, config.ramp_down_s,
                                  config.min_pulse_width_us)
        self._node_stopped = node_stopped
        self._log = log       # must never wait (``log_writer.BackgroundLog`` in the process)
        self._log_dropped = log_dropped
        self._requested: Tuple[List[float], List[float]] = ([0.0] * NUM_CHANNELS,
                                                            [0.0] * NUM_CHANNELS)
        self._applied: Optional[Tuple[List[float], List[float]]] = None
        self._last_message_s: Optional[float] = None
        self._next_check_s = 0.0
        self.orphaned = ''
        self._orphan_s = 0.0
        self._orphan_from: List[int] = [0] * NUM_CHANNELS
        self._orphan_current: List[int] = [0] * NUM_CHANNELS
        self.node_gone = False
        self.finished = False
        self.stop_confirmed = False   # when finished: whether the device confirmed its Stop
        self._may_deliver = False     # the channel list ran since the device last confirmed Stop
        self.limited = False
        self.arm_id = 0
        self.node_seq = 0
        self.bad_messages = 0
        self.longest_wait_s = 0.0
        self.longest_work_s = 0.0
        self.scheduler = 'normal'
        self._now = 0.0
        self._closing_until: Optional[float] = None
        self._last_fault = ''

    # --- the node's messages ----------------------------------------------------------------

    def message(self, message: Dict, now_s: float) -> None:
        """Take one message of the node (a malformed one is counted and dropped)."""
        self._last_message_s = now_s
        op = message.get('op')
        malformed = _malformed(message)
        if not malformed and op == 'output' and not self._valid_output(message):
            malformed = 'output refused (not 8 whole values within the device limits)'
        if malformed:
            self.bad_messages += 1
            self._log(f'message refused ({malformed}): {str(message)[:120]}')
            return
        if 'seq' in message:
            self.node_seq = message['seq']
        if op == 'output':
            # On the wire grid whatever the node sent: whole units, off below the minimum width.
            self._requested = quantise(message['w'], message['c'],
                                       self.config.min_pulse_width_us)
            if message.get('fresh'):
                self.bound.fresh(now_s)
            self._apply(now_s, bool(message.get('answer')))
        elif op == 'arm':
            self._arm(message['id'], now_s)
        elif op == 'stop':
            self._requested = ([0.0] * NUM_CHANNELS, [0.0] * NUM_CHANNELS)
            self.link.stop(now_s)
        elif op == 'close':
            self.close(now_s)

    def _valid_output(self, message: Dict) -> bool:
        """Whether an output message holds values the device may be sent."""
        limits = DEVICE_LIMITS[self.config.link.protocol]
        for key, limit in (('w', limits.max_pulse_width_us), ('c', limits.max_current_ma)):
            values = message.get(key)
            if not isinstance(values, list) or len(values) != NUM_CHANNELS:
                return False
            for value in values:
                if type(value) not in (int, float) or not 0 <= value <= limit:
                    return False      # (NaN fails the comparison, inf the limit)
        return True

    def _arm(self, arm_id: int, now_s: float) -> None:
        self.arm_id = arm_id
        if self.orphaned:
            self._log(f're-armed by the node after: {self.orphaned}')
        self.orphaned = ''
        self._requested = ([0.0] * NUM_CHANNELS, [0.0] * NUM_CHANNELS)
        self.bound.reset(now_s)
        if self.link.clear_fault() and self.link.state == LinkState.READY:
            self._may_deliver = True
            self.link.start([0] * NUM_CHANNELS, [0] * NUM_CHANNELS, now_s)

    def _apply(self, now_s: float, answer: bool) -> None:
        """Write the node's output within the silence bound (one packet if ``answer``)."""
        if self.orphaned:
            return
        if self.link.state == LinkState.STIMULATING and not self.link.faulted:
            passes = self.bound.passes(now_s)
            if passes and not answer and self._requested is self._applied:
                return        # written already, and nothing to limit
            self._applied = self._requested
            width, current = self._requested
            self.limited = False
            if not passes:
                width, current = self.bound.limit(now_s, width, current)
                self.limited = (width, current) != self._requested
            self.link.update(width, current, now_s, answer)
        else:
            self.limited = False
            if answer:
                self.link.idle(now_s)

    def close(self, now_s: float) -> None:
        """Stop, and finish once the device confirmed it (or after ``linger_s``)."""
        if self._closing_until is None:
            self.link.stop(now_s)
            self._closing_until = now_s + self.config.linger_s

    def node_lost(self, now_s: float) -> None:
        """Take the news that the node's end of the socket closed: it exited or died."""
        self.node_gone = True
        if not self.orphaned and self._closing_until is None:
            self._orphan('the stimulator node is gone (its connection closed)', now_s)

    # --- the clock ----------------------------------------------------------------------------

    def tick(self, now_s: float) -> None:
        """Poll the device, apply the wall-clock guards, end when asked to or orphaned."""
        self._now = now_s
        self.link.poll(now_s)
        view = self.link.device
        if self.link.state == LinkState.STIMULATING:
            self._may_deliver = True
        elif view.confirmed and not view.output.running:
            self._may_deliver = False
        if self.orphaned:
            self._orphan_ramp(now_s)
        else:
            self._check_node(now_s)
            self._apply(now_s, answer=False)
        if self.link.fault != self._last_fault and self.link.fault:
            self._log(f'fault: {self.link.fault}')
        self._last_fault = self.link.fault
        done_s = self._closing_until if self._closing_until is not None else (
            self._orphan_s + self.config.linger_s if self.node_gone else None)
        if done_s is None:
            return
        # A device that may deliver gets its Stop written (the port reopened if it was lost)
        # until it confirms it: on ScienceMode1 nothing else would ever stop it.
        if not self._may_deliver or now_s >= done_s:
            self.link.close()
            self.finished = True
            self.stop_confirmed = not self._may_deliver
            if self._may_deliver:
                self._log('closing without a confirmed Stop: the device may still stimulate')

    def _check_node(self, now_s: float) -> None:
        if self._last_message_s is None or now_s < self._next_check_s or \
                now_s - self._last_message_s <= self.config.heartbeat_timeout_s:
            return
        self._next_check_s = now_s + STOPPED_CHECK_S
        if self._node_stopped():
            self._orphan('the stimulator node process is stopped (SIGSTOP or a debugger)',
                         now_s)

    def _orphan(self, reason: str, now_s: float) -> None:
        self.orphaned = reason
        self._orphan_s = now_s
        desired = self.link.desired
        if desired is not None and desired.running:
            self._orphan_from, self._orphan_current = list(desired.width), list(desired.current)
        else:
            self._orphan_from, self._orphan_current = [0] * NUM_CHANNELS, [0] * NUM_CHANNELS
        self._orphan_ramp(now_s)
        self._log(f'{reason}: ramping down over {self.config.orphan_ramp_s} s, then Stop')

    def _orphan_ramp(self, now_s: float) -> None:
        if self.link.state != LinkState.STIMULATING or self.link.faulted:
            return
        elapsed = now_s - self._orphan_s
        fraction = 1.0 - elapsed / self.config.orphan_ramp_s if self.config.orphan_ramp_s > 0 \
            else 0.0
        if fraction <= 0.0:
            self.link.latch_fault(self.orphaned)
            return
        width, current = quantise([w * fraction for w in self._orphan_from],
                                  self._orphan_current, self.config.min_pulse_width_us)
        self.limited = True
        self.link.update([int(w) for w in width], [int(c) for c in current], now_s, False)

    # --- reporting ----------------------------------------------------------------------------

    def status(self) -> IoStatus:
        """Return the status for the node."""
        link = self.link
        view = link.device
        return IoStatus(
            link_state=int(link.state), faulted=link.faulted, fault=link.fault,
            last_open_error=link.last_open_error, known=view.known,
            running=view.output.running, width=list(view.output.width),
            current=list(view.output.current), confirmed=view.confirmed,
            unanswered=view.unanswered, limited=self.limited, orphaned=self.orphaned,
            arm_id=self.arm_id, node_seq=self.node_seq, bad_messages=self.bad_messages,
            t_s=self._now, longest_wait_s=self.longest_wait_s,
            longest_work_s=self.longest_work_s, scheduler=self.scheduler,
            counters={**vars(link.counters), 'log_lines_dropped': self._log_dropped()})


class MessageReader:
    """
    Split the node's byte stream into lines, each byte looked at once.

    A line longer than ``max_bytes`` is refused: dropped as it arrives, up to its newline, and
    counted in ``refused``. So the buffer stays under ``max_bytes`` whatever the node sends.
    """

    def __init__(self, max_bytes: int = MAX_MESSAGE_BYTES) -> None:
        self.max_bytes = max_bytes
        self.refused = 0
        self._partial = bytearray()
        self._dropping = False     # inside a refused line, until its newline

    def feed(self, data: bytes) -> List[bytes]:
        """Take what the socket gave; return the whole lines it completed."""
        lines: List[bytes] = []
        start = 0
        while start <= len(data):
            end = data.find(b'\n', start)
            piece = memoryview(data)[start:len(data) if end < 0 else end]
            if not self._dropping:
                if len(self._partial) + len(piece) > self.max_bytes:
                    self._dropping = True
                    self._partial.clear()
                    self.refused += 1
                else:
                    self._partial += piece
            if end < 0:
                break
            if not self._dropping:
                lines.append(bytes(self._partial))
            self._partial.clear()
            self._dropping = False
            start = end + 1
        return lines


class LocalPort:
    """The guardian's logic in this process, on the caller's clock (tests, batch runs)."""

    def __init__(self, guardian: Guardian, clock: Callable[[], float]) -> None:
        self.guardian = guardian
        self.clock = clock
        self.deaths = 0
        self.last_death = ''

    def send(self, message: Dict) -> bool:
        """Hand a message to the guardian at once (after reading the device, as ``serve``)."""
        now = self.clock()
        self.guardian.tick(now)
        self.guardian.message(message, now)
        return True

    def status(self) -> IoStatus:
        """Return the guardian's status."""
        return self.guardian.status()

    def alive(self) -> bool:
        """Whether the guardian still runs."""
        return not self.guardian.finished

    def tick(self, now_s: float) -> None:
        """Run the guardian's clock to ``now_s`` (nothing once it finished, as ``serve``)."""
        if not self.guardian.finished:
            self.guardian.tick(now_s)


def serve(sock: socket.socket, guardian: Guardian, clock: Callable[[], float] = time.monotonic,
          stop_requested: Callable[[], bool] = lambda: False) -> None:
    """Run the guardian: wait on the node's socket and the port, tick, report, until finished."""
    sock.setblocking(False)
    reader = MessageReader()
    outbox = bytearray()
    last_report: Optional[IoStatus] = None
    last_report_s = float('-inf')
    last_turn = clock()
    turn_start: Optional[float] = None
    while not guardian.finished:
        if turn_start is not None:   # the last turn's own work: ticks, writes, logs, reports
            guardian.longest_work_s = max(guardian.longest_work_s, clock() - turn_start)
        readable: List[Union[socket.socket, int]] = [] if guardian.node_gone else [sock]
        serial = guardian.link.fileno()
        if serial is not None:
            readable.append(serial)
        writable = [sock] if outbox and not guardian.node_gone else []
        ready, _, _ = select.select(readable, writable, [], LOOP_PERIOD_S)
        now = clock()
        guardian.longest_wait_s = max(guardian.longest_wait_s, now - last_turn)
        last_turn = turn_start = now
        guardian.tick(now)
        if sock in ready:
            try:
                data = sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                data = None
            except OSError:
                data = b''
            if data == b'':
                guardian.node_lost(now)
            elif data:
                refused = reader.refused
                for line in reader.feed(data):
                    _take(guardian, line, now)
                if reader.refused > refused:
                    guardian.bad_messages += reader.refused - refused
                    guardian._log(f'message longer than {reader.max_bytes} bytes refused')
        if stop_requested():
            guardian.close(now)
        if guardian.node_gone:
            continue
        status = guardian.status()
        changed = last_report is None or replace(
            status, t_s=last_report.t_s, longest_wait_s=last_report.longest_wait_s,
            longest_work_s=last_report.longest_work_s) != last_report
        if not outbox and (changed or now - last_report_s >= STATUS_PERIOD_S):
            outbox += (json.dumps(asdict(status)) + '\n').encode()
            last_report, last_report_s = status, now
        if outbox:
            try:
                del outbox[:sock.send(outbox)]
            except (BlockingIOError, InterruptedError):
                pass          # the node is not reading (stalled): report again later
            except OSError:
                guardian.node_lost(now)


def _take(guardian: Guardian, line: bytes, now_s: float) -> None:
    try:
        message = json.loads(line)
    except (ValueError, RecursionError):     # not JSON, or nested too deep to parse
        message = None
    if isinstance(message, dict):
        guardian.message(message, now_s)
    else:
        guardian.bad_messages += 1
        guardian._log(f'malformed message ignored: {line[:80]!r}')


def realtime(priority: int) -> str:
    """Ask for SCHED_FIFO at ``priority`` (if > 0); return how the process is scheduled."""
    if priority <= 0:
        return 'normal'
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as error:   # no CAP_SYS_NICE or rtprio limit, not Linux
        return f'normal (SCHED_FIFO {priority} refused: {error})'
    return f'SCHED_FIFO {priority}'


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the guardian process (started by the stimulator node)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--fd', type=int, required=True, help='socket to the node')
    parser.add_argument('--node-pid', type=int, required=True)
    parser.add_argument('--config', required=True, help='GuardianConfig as JSON')
    args = parser.parse_args(argv)
    config = GuardianConfig.from_json(args.config)
    terminate = []
    signal.signal(signal.SIGTERM, lambda signum, frame: terminate.append(signum))
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the node shuts it down, not the terminal

    # Never a blocking write to the node's stderr: a pipe nobody drains would hold the Stop.
    writer = BackgroundLog(sys.stderr.fileno())

    def log(text: str) -> None:
        writer(f'[stimulator guardian {os.getpid()}] {text}')

    link = StimulatorLink(config.link, open_serial(config.port, config.link.protocol))
    guardian = Guardian(config, link, lambda: process_stopped(args.node_pid), log,
                        lambda: writer.dropped)
    guardian.scheduler = realtime(config.realtime_priority)
    log(f'{config.link.protocol} on {config.port} for node {args.node_pid}, scheduled '
        f'{guardian.scheduler}')
    try:
        serve(socket.socket(fileno=args.fd), guardian, stop_requested=lambda: bool(terminate))
    except BaseException:
        # A bug must not leave the device stimulating: one last Stop, then fail loudly.
        link.close()
        raise
    log('stopped' if guardian.stop_confirmed else 'stopped, the Stop not confirmed by the device')
    writer.close(LOG_FLUSH_S)
    return 0 if guardian.stop_confirmed else EXIT_STOP_UNCONFIRMED


if __name__ == '__main__':
    sys.exit(main())
