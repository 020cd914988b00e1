"""
What the stimulator node does, without ROS: filter commands, apply the envelope, talk to the I/O.

``StimulatorCore`` ties a ``CommandFilter`` (phase, staleness, order) and the ``SafetyEnvelope``
to the device I/O ``port``: the guardian process (``guardian_client.GuardianProcess``) in the
node, or the same logic in-process (``guardian.LocalPort``) in tests. Every command is answered
at once with one ``output`` message (the guardian writes one packet for it); ``tick`` (the node's
timer) latches the guardian's faults into the envelope and sends the envelope's output whenever
it changes (rate bound, timeout hold and ramp-down). What it reports as delivered is what the
device confirmed, from the guardian's status. ``EnvelopeClock`` gives the envelope a monotone
time that follows the node clock and, if that clock stalls (a lockstep /clock that stopped),
the steady wall clock, so a ramp-down still happens.
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Protocol, Sequence, Tuple

from fes_common.contract import ESTOP, FAULT, NUM_CHANNELS, SITTING
from fes_stimulator.command_authority import Authority
from fes_stimulator.current_density import current_density_ma_cm2
from fes_stimulator.envelope import EnvelopeState, LATCHED, SafetyEnvelope
from fes_stimulator.guardian import IoStatus
from fes_stimulator.link import LinkState

SEQUENCE_MODULUS = 2 ** 32


class DevicePort(Protocol):
    """
    The device I/O as the core sees it: messages out, status in.

    ``deaths`` counts the device I/O processes that died (``last_death`` says how): a successor
    may already run, so the core judges a death by this count, not by ``alive``.
    """

    deaths: int
    last_death: str

    def send(self, message: Dict) -> bool:
        """Send one message to the device I/O."""

    def status(self) -> IoStatus:
        """Return its latest status."""

    def alive(self) -> bool:
        """Whether it runs."""


class EnvelopeClock:
    """
    Monotone time that advances with the node clock, or with the wall clock while it is stalled.

    The envelope's hold and ramp-down run on this time. It advances by what the node clock
    advances (sim time in lockstep, so a lockstep graph is deterministic) and, once the node
    clock has not advanced for ``stall_s`` of wall time (a /clock that stopped), by the wall
    clock, so a silent controller still ends in a ramp-down. After a stall it goes on from where
    it is at the node clock's rate: it never jumps back and never freezes.
    """

    def __init__(self, stall_s: float) -> None:
        self.stall_s = stall_s
        self.stalled = False
        self._clock_s: Optional[float] = None
        self._wall_at_clock_s = 0.0
        self._wall_last_s = 0.0
        self._t_s = 0.0

    def now(self, clock_s: float, wall_s: float) -> float:
        """Return the envelope time for a node-clock reading and a steady wall-clock reading."""
        if self._clock_s is None:
            self._clock_s, self._t_s = clock_s, clock_s
            self._wall_at_clock_s = wall_s
        elif clock_s > self._clock_s:
            self._t_s += clock_s - self._clock_s
            self._clock_s = clock_s
            self._wall_at_clock_s = wall_s
            self.stalled = False
        elif wall_s - self._wall_at_clock_s > self.stall_s:
            # The whole silence counts once the stall is detected, then each wall step.
            since = self._wall_at_clock_s if not self.stalled else self._wall_last_s
            self._t_s += max(0.0, wall_s - since)
            self.stalled = True
        self._wall_last_s = wall_s
        return self._t_s


@dataclass(frozen=True)
class FilterConfig:
    """Rules for commands before they reach the envelope."""

    max_age_s: float = 0.1           # stamp older (or newer) than this: stale
    new_stream_after_s: float = 1.0  # silence after which a source may restart its sequence
    max_sequence_step: int = 100     # a bigger step within a stream is refused (not a loss)...
    max_sequence_rate_hz: float = 1000.0   # ...beyond what this many commands a second add


PHASE_HISTORY = 16   # lockstep: the supervisor's transitions kept to judge commands by stamp


class CommandFilter:
    """
    Reject commands of the wrong phase, stale commands and out-of-order sequences.

    The phase a command must name: in real time the current phase (the newest heard). In
    lockstep (``by_stamp``) the phase in force at the command's sample, from the transitions
    heard and their stamps (a transition decided on sample k is stamped with it and applies
    from sample k + 1 on, docs/contracts.md): the command of the sample a transition was
    decided on names the phase before it, and may arrive after the transition, or before it.
    Judged by stamp, whether a command passes depends on the samples alone, not on which of
    the two messages the node took first. At a transition's own stamp both phases pass (the
    supervisor also stamps transitions decided between samples, with its clock).
    """

    def __init__(self, config: FilterConfig, by_stamp: bool = False) -> None:
        self.config = config
        self.by_stamp = by_stamp
        self.phase: Optional[int] = None
        self._last: Dict[str, Tuple[int, float]] = {}
        self._last_source: Optional[str] = None
        self._history: List[Tuple[float, int]] = []   # (stamp, phase), in the order heard

    def heard(self, phase: int, stamp_s: float) -> None:
        """Take a phase message of the supervisor: the current phase and its stamp."""
        self.phase = phase
        self._history.append((stamp_s, phase))
        del self._history[:-PHASE_HISTORY]

    def phases_at(self, stamp_s: float) -> Tuple[int, ...]:
        """Return the phases a command stamped ``stamp_s`` may name (see the class)."""
        if not self.by_stamp or not self._history:
            return () if self.phase is None else (self.phase,)
        before = [p for s, p in self._history if s < stamp_s]
        at = [p for s, p in self._history if s <= stamp_s]
        # Stamped before every transition kept: only the oldest kept can be judged by.
        in_force = before[-1] if before else self._history[0][1]
        return tuple(dict.fromkeys([in_force] + at[-1:]))

    def check(self, t_s: float, stamp_s: float, source: str, phase: int,
              sequence: int, clock_s: Optional[float] = None,
              only_continuation: bool = False) -> str:
        """
        Return why the command is rejected, or '' if it passes.

        Staleness compares the stamp with ``clock_s``, the node clock the stamps are on (it
        defaults to ``t_s``): the envelope time may have run ahead of it during a clock stall.
        With ``only_continuation`` (a contested topic) only the next command of the stream
        accepted last passes.
        """
        if self.phase is None:
            return 'no phase received yet'
        allowed = self.phases_at(stamp_s)
        if phase not in allowed:
            if not self.by_stamp:
                return f'phase {phase} is not the current phase {self.phase}'
            return (f'phase {phase} is not the phase in force at its stamp '
                    f'({" or ".join(str(p) for p in allowed)})')
        age = (t_s if clock_s is None else clock_s) - stamp_s
        if not abs(age) <= self.config.max_age_s:
            return f'stale: stamp is {age:.3f} s from now'
        last = self._last.get(source)
        if last is not None and t_s - last[1] <= self.config.new_stream_after_s:
            step = (sequence - last[0]) % SEQUENCE_MODULUS
            if step == 0 or step >= SEQUENCE_MODULUS // 2:
                return f'out of order: sequence {sequence} after {last[0]}'
            if step > self._allowed_step(t_s, last[1]):
                # Not the stream's next command: refused, and the stream's tracking untouched,
                # so a forged high sequence cannot lock the genuine sender out.
                return f'sequence jump: {sequence} after {last[0]}'
        if only_continuation and not self.continues(t_s, source, sequence):
            return 'contested: not the continuation of the last accepted stream'
        self._last[source] = (sequence, t_s)
        self._last_source = source
        return ''

    def continues(self, t_s: float, source: str, sequence: int) -> bool:
        """Whether a command continues the stream of the last accepted one (same source)."""
        last = self._last.get(source)
        if source != self._last_source or last is None:
            return False
        step = (sequence - last[0]) % SEQUENCE_MODULUS
        return 0 < step <= self._allowed_step(t_s, last[1])

    def _allowed_step(self, t_s: float, last_t_s: float) -> float:
        """
        Return the largest sequence step taken as the same stream after ``t_s - last_t_s``.

        Commands lost while this node was stalled (the subscription keeps the last few) make a
        genuine stream jump by as many as its rate sent meanwhile: that is not refused.
        """
        return (self.config.max_sequence_step +
                self.config.max_sequence_rate_hz * max(0.0, t_s - last_t_s))


@dataclass
class LastCommand:
    """The last accepted command, for stim/state."""

    source: str = ''
    phase: int = 0
    sequence: int = 0
    t_s: Optional[float] = None


@dataclass(frozen=True)
class OutputReport:
    """The output as stim/state reports it, derived from one status of the device I/O."""

    io: IoStatus
    device_state: int
    pulse_width_us: List[float]
    current_ma: List[float]
    output_confirmed: bool
    current_density_ma_cm2: List[float]


class StimulatorCore:
    """The stimulator's logic: lifecycle activity, commands, e-stop, re-arm, periodic tick."""

    def __init__(self, envelope: SafetyEnvelope, port: DevicePort,
                 command_filter: CommandFilter, frequency_hz: float,
                 electrode_area_cm2: Sequence[float], density_warning_ma_cm2: float,
                 authority: Optional[Authority] = None, lockstep: bool = False) -> None:
        self.envelope = envelope
        # Lockstep: only a command's answer moves the output up (the rise is applied there);
        # the tick still applies the command timeout (hold, ramp-down) and the latches.
        self.lockstep = lockstep
        self.authority = authority       # None: no graph to judge (in-process use)
        self.ceiling: Optional[Tuple[List[float], List[float]]] = None
        self.phases_refused = 0
        self.deferred_phase: Optional[int] = None     # a SITTING after a loss, see set_phase
        self.phases_deferred = 0
        self.port = port
        self.filter = command_filter
        self.frequency_hz = frequency_hz
        self.electrode_area_cm2 = list(electrode_area_cm2)
        self.density_warning_ma_cm2 = density_warning_ma_cm2
        self.active = False
        self.commands_received = 0
        self.commands_rejected = 0
        self.last_rejection = ''
        self.last = LastCommand()
        self._arm_id = 0
        self._deaths_at_arm = port.deaths
        self._seq = 0          # of the messages sent that may change the output
        self._sent_output: Optional[Tuple[List[int], List[int]]] = None
        # The output sent in answer to the last command (what the device I/O writes for it).
        self.last_answer: Tuple[List[int], List[int]] = ([0] * NUM_CHANNELS,
                                                         [0] * NUM_CHANNELS)

    @property
    def io(self) -> IoStatus:
        """Return the device I/O's latest status."""
        return self.port.status()

    def _send(self, message: Dict) -> bool:
        """Send a message that may change the output, numbered so its status can be matched."""
        self._seq += 1
        message['seq'] = self._seq
        return self.port.send(message)

    def output_confirmed(self, io: Optional[IoStatus] = None) -> bool:
        """
        Return whether ``delivered`` is what the device delivers.

        The device confirmed it, in a status that reflects every message this core sent (a
        status from before the latest output message cannot speak for it). Every reporting
        method takes an ``io`` snapshot: the status is replaced at any moment by the thread
        that reads the device I/O, and one report must come from one status.
        """
        io = self.io if io is None else io
        return io.confirmed and io.node_seq >= self._seq

    def device_may_deliver(self, io: Optional[IoStatus] = None) -> bool:
        """Return whether the device may be stimulating (unless it confirmed it stopped)."""
        io = self.io if io is None else io
        return not (self.output_confirmed(io) and not io.running)

    # --- lifecycle ------------------------------------------------------------------------

    def activate(self, t_s: float) -> Tuple[bool, str]:
        """
        Arm: allowed only with the link up; output starts at zero.

        An e-stop or fault latch survives the lifecycle: activation then leaves it latched
        (only ``rearm`` clears it).
        """
        if not self.port.alive() or not self.io.connected:
            return False, f'device link is not up ({self.io.last_open_error or "connecting"})'
        self.active = True
        if self.envelope.state in (EnvelopeState.ESTOP, EnvelopeState.FAULT):
            return True, f'active, still latched ({self.envelope.reason}): rearm resumes'
        return self.rearm(t_s)

    def deactivate(self, t_s: float) -> None:
        """Stop output (Stop on the wire) and disarm; a latch stays latched."""
        self.active = False
        self.envelope.disarm('inactive')
        self._send({'op': 'stop'})

    # --- inputs ---------------------------------------------------------------------------

    def set_phase(self, t_s: float, phase: int, stamp_s: Optional[float] = None) -> bool:
        """
        Take the supervisor's phase (``stamp_s``: its stamp); entering ESTOP is an e-stop.

        The e-stop acts on arrival, whatever the stamp. While the phase publishers are contested
        only ESTOP and FAULT (which never raise the output) are followed; other phases are
        refused and counted. Return whether it was followed (or deferred).

        SITTING after a lapse of the supervisor's liveliness (live), while the output is not
        zero, is deferred until it is: a supervisor that says SITTING then has been restarted
        and does not know the patient stands, and the controller keeps its reaction to the loss
        (the standing pattern held, then ramped to zero), labelled with the phase before the
        loss, until its output is zero (docs/contracts.md, "A lost supervisor"). Following
        SITTING at once would refuse those commands, and the stimulator's own silence reaction
        (hold, ramp-down) would cut the hold short. While deferred, commands labelled with
        either phase are taken, and no channel may rise.
        """
        if self.authority is not None and \
                not self.authority.phase_allowed(phase, (ESTOP, FAULT)):
            self.phases_refused += 1
            return False
        if phase == SITTING and self.authority is not None and \
                self.authority.lost_since_phase and self.filter.phase not in (None, SITTING) \
                and self._output_on():
            if self.deferred_phase is None:
                self.phases_deferred += 1
            self.deferred_phase = phase
            self.judge_authority(t_s)
            return True
        self.deferred_phase = None
        if self.authority is not None:
            self.authority.lost_since_phase = False
        entering = phase == ESTOP and self.filter.phase != ESTOP
        self.filter.heard(phase, t_s if stamp_s is None else stamp_s)
        if entering:
            # Only entering ESTOP latches: a repeated ESTOP message must not undo a re-arm.
            self.emergency_stop(t_s, 'phase ESTOP')
        return True

    def _output_on(self) -> bool:
        """Whether the output last sent to the device I/O is not zero."""
        return self._sent_output is not None and any(self._sent_output[0])

    def _apply_deferred(self, t_s: float) -> None:
        """Follow a deferred SITTING once the output sent is zero."""
        if self.deferred_phase is not None and not self._output_on():
            phase, self.deferred_phase = self.deferred_phase, None
            self.filter.heard(phase, t_s)
            if self.authority is not None:
                self.authority.lost_since_phase = False

    def command(self, t_s: float, stamp_s: float, source: str, phase: int, sequence: int,
                pulse_width_us: Sequence[float], current_ma: Sequence[float],
                clock_s: Optional[float] = None) -> str:
        """
        Take a command and answer it at once; return the rejection, or ''.

        Every command gets exactly one ``output`` message with ``answer`` set, which the device
        I/O answers with exactly one packet: the envelope's output while the channel list runs
        (accepted or not: a rejected command re-sends what is safe), otherwise a harmless one.
        So the link's traffic follows the controller, and a lockstep plant waiting on the device
        hears from it every period. Only an accepted command is ``fresh`` (it restarts the
        wall-clock silence bound of the device I/O).
        """
        self.commands_received += 1
        self.judge_authority(t_s)
        if not self.active:
            reason = 'stimulator is not active'
        elif self.filter.phase == ESTOP:
            # Re-arming is allowed in ESTOP (the supervisor waits for it before its RESET), but
            # nothing is stimulated until the supervisor has left ESTOP.
            reason = 'phase is ESTOP: output zero until the supervisor leaves it'
        elif self.authority is not None and not (self.authority.commands.sole() or
                                                 self.authority.commands.contested()):
            reason = 'no publisher of stim/command from the configured controller in the graph'
        else:
            # Only the continuation of the accepted stream while stim/command is contested (a
            # stray might pose as a new source). A contested phase alone keeps the ceiling and
            # refuses phases, but the sole controller may change its source: its reaction to a
            # lost supervisor goes from fault_hold to fault_ramp_down while a restarted
            # supervisor and the crashed one's endpoints are both in the graph.
            contested = self.authority is not None and self.authority.commands.contested()
            checked = phase
            if (self.deferred_phase is not None and phase == self.deferred_phase
                    and self.filter.phase is not None):
                checked = self.filter.phase      # the controller already follows it
            reason = self.filter.check(t_s, stamp_s, source, checked, sequence, clock_s,
                                       only_continuation=contested)
        if not reason and self.ceiling is not None:
            pulse_width_us = [min(v, m) for v, m in zip(pulse_width_us, self.ceiling[0])]
            current_ma = [min(v, m) for v, m in zip(current_ma, self.ceiling[1])]
        if not reason and not self.envelope.command(t_s, pulse_width_us, current_ma):
            reason = f'envelope refused it ({self.envelope.state.name.lower()})'
        if reason:
            self.commands_rejected += 1
            self.last_rejection = reason
        else:
            self.last = LastCommand(source, phase, sequence, t_s)
        self._send_output(t_s, fresh=not reason, answer=True)
        self._apply_deferred(t_s)
        return reason

    def emergency_stop(self, t_s: float, reason: str = 'emergency stop') -> bool:
        """Latch the e-stop and send Stop at once; return whether it reached the device I/O."""
        self.envelope.emergency_stop(reason)
        return self._send({'op': 'stop'})

    def rearm(self, t_s: float) -> Tuple[bool, str]:
        """
        Clear e-stop and fault latches if it is safe; restart the channel list at zero.

        Armed already (nothing latched): nothing changes, so a re-arm neither cuts the output
        of a standing patient nor lets it jump back from a restarted channel list.
        """
        if not self.active:
            return False, 'stimulator is not active'
        if not self.port.alive() or not self.io.connected:
            return False, 'device link is not up'
        if self.envelope.armed and self._arm_id > 0:
            return True, 'already armed: nothing latched'
        self.envelope.rearm()
        self._arm_id += 1
        self._deaths_at_arm = self.port.deaths
        self._sent_output = None
        if not self._send({'op': 'arm', 'id': self._arm_id}):
            self.envelope.fault('could not reach the device I/O process')
            return False, 'could not reach the device I/O process'
        return True, 'armed'

    # --- periodic -------------------------------------------------------------------------

    def tick(self, t_s: float) -> None:
        """
        Latch the device I/O's faults and the authority's, send the output when it changed.

        In real time the tick moves the rise toward the target too; in lockstep only the
        command timeout and the latches (the rise is applied at the next command's answer), so
        each period's command gives exactly one output, whatever the wall-clock timer did.
        """
        self._latch_io_fault()
        self.judge_authority(t_s)
        self._send_output(t_s, fresh=False, answer=False, rise=not self.lockstep)
        self._apply_deferred(t_s)

    def judge_authority(self, t_s: float) -> None:
        """
        Apply the graph's verdict: the ``fault`` reaction, the ceiling while no rise is allowed.

        While a topic is contested or the supervisor is not seen alive, no channel may rise above
        what was last sent (the ceiling only falls), so neither a foreign publisher nor a phase
        from a supervisor that cannot be seen alive can raise the output.
        """
        if self.authority is None:
            return
        fault = self.authority.latch_fault()
        if fault and self.envelope.state not in LATCHED:
            self.envelope.fault(fault)
        if self.authority.may_rise() and self.deferred_phase is None:
            self.ceiling = None
            return
        sent = self._sent_output or ([0] * NUM_CHANNELS, [0] * NUM_CHANNELS)
        if self.ceiling is None:
            self.ceiling = ([float(w) for w in sent[0]], [float(c) for c in sent[1]])
        else:
            self.ceiling = ([min(m, float(w)) for m, w in zip(self.ceiling[0], sent[0])],
                            [min(m, float(c)) for m, c in zip(self.ceiling[1], sent[1])])
        self.envelope.limit_targets(*self.ceiling)

    def _latch_io_fault(self) -> None:
        if self.envelope.state in LATCHED:
            return
        if self.port.deaths != self._deaths_at_arm:
            # Latched on the death itself: the node may have started a successor already, whose
            # status (arm_id 0, its Stop) says nothing of the output this arm started.
            self.envelope.fault(f'the device I/O process died ({self.port.last_death}); a new '
                                'one stopped the device: re-arm to resume')
            return
        if not self.port.alive():
            self.envelope.fault('the device I/O process died')
            return
        io = self.io
        if io.arm_id < self._arm_id:
            return          # a status from before the last re-arm
        if io.faulted or io.link_state == LinkState.DISCONNECTED:
            self.envelope.fault(io.fault or 'serial port lost')

    def _send_output(self, t_s: float, fresh: bool, answer: bool, rise: bool = True) -> None:
        width, current = self.envelope.output(t_s, rise)
        values = ([int(w) for w in width], [int(c) for c in current])
        if answer or values != self._sent_output:
            self._send({'op': 'output', 'w': values[0], 'c': values[1], 'fresh': fresh,
                        'answer': answer})
            self._sent_output = values
        if answer:
            self.last_answer = values

    # --- reporting ------------------------------------------------------------------------

    def delivered(self, io: Optional[IoStatus] = None) -> Tuple[List[float], List[float]]:
        """Return what the device confirmed it delivers (zero unless its channel list runs)."""
        io = self.io if io is None else io
        if not io.running:
            return [0.0] * NUM_CHANNELS, [0.0] * NUM_CHANNELS
        return [float(w) for w in io.width], [float(c) for c in io.current]

    def current_density(self, io: Optional[IoStatus] = None) -> List[float]:
        """Return the rms current density of what is delivered, per channel (mA/cm^2)."""
        width, current = self.delivered(io)
        return current_density_ma_cm2(current, width, self.frequency_hz,
                                      self.electrode_area_cm2)

    def density_warnings(self) -> List[int]:
        """Return the channels (0-based) above the current density warning level."""
        return [c for c, d in enumerate(self.current_density())
                if d > self.density_warning_ma_cm2]

    def device_state(self, io: Optional[IoStatus] = None) -> int:
        """Return the DEVICE_* state of fes_msgs/StimulatorState."""
        io = self.io if io is None else io
        if not self.port.alive() or io.link_state == LinkState.DISCONNECTED:
            return int(LinkState.DISCONNECTED)
        if io.faulted:
            return 4
        if io.link_state == LinkState.CONNECTING:
            return int(LinkState.CONNECTING)
        return int(LinkState.STIMULATING if self.device_may_deliver(io) else LinkState.READY)

    def report(self) -> 'OutputReport':
        """Return what stim/state says of the output, all of it from one status."""
        io = self.io
        width, current = self.delivered(io)
        return OutputReport(io, self.device_state(io), width, current,
                            self.output_confirmed(io), self.current_density(io))

    def command_age_s(self, t_s: float) -> float:
        """Return the time since the last accepted command (inf if none)."""
        return math.inf if self.last.t_s is None else t_s - self.last.t_s
