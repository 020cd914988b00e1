"""
Offline replay: a recorded session's sensor stream through any controller, and the differences.

The controller follows the duck-typed API of docs/contracts.md (``reset()``, ``step(t_s, angles,
velocities) -> (pulse_width_us[8], current_ma[8])``, optional ``name``); if it has
``set_phase(phase, previous_phase)`` (as the phase switch of the controller node does), it is
told the recorded phase. To reproduce the recorded commands exactly, the replay feeds exactly
what the controller node used: the joint_states samples the recorded commands answer (matched by
header stamp, the command's ``header.stamp`` being the sample's), in stamp order, with
``t_s = stamp.sec + 1e-9 * stamp.nanosec``, and the phase each command says it was computed for
(``StimulationCommand.phase``), with its ``previous_phase`` from the recorded ``phase`` topic.
"""

import dataclasses
from typing import Dict, List, Mapping, Optional, Sequence, Set, Tuple

from fes_recording import bag_reader
import numpy as np

NUM_CHANNELS = 8


@dataclasses.dataclass
class Sample:
    """One joint_states message: the controller's input."""

    log_ns: int
    stamp_ns: int
    t_s: float
    angles: Dict[str, float]
    velocities: Dict[str, float]


@dataclasses.dataclass
class PhaseChange:
    """One message of the phase topic."""

    log_ns: int
    phase: int
    previous_phase: int


@dataclasses.dataclass
class Command:
    """One stimulation command, recorded or recomputed (float32 like the message)."""

    log_ns: int
    stamp_ns: int
    phase: int
    source: str
    pulse_width_us: np.ndarray
    current_ma: np.ndarray


@dataclasses.dataclass
class Session:
    """The replay's inputs and references, decoded from one recording."""

    samples: List[Sample]
    phases: List[PhaseChange]
    commands: List[Command]
    metadata: Dict[str, Dict[str, str]]


@dataclasses.dataclass
class ChannelDifference:
    """Differences of one channel over the matched commands."""

    channel: int                # 1..8
    max_abs_pulse_width_us: float
    max_abs_current_ma: float
    rms_pulse_width_us: float
    differing: int              # commands where this channel differs in width or current


@dataclasses.dataclass
class Comparison:
    """Recomputed commands against the recorded ones, matched by header stamp."""

    matched: int
    recorded_only: int          # recorded commands answering a recorded sample, not recomputed
    recomputed_only: int        # recomputed commands with no recorded one at their stamp
    phase_mismatches: int
    channels: List[ChannelDifference]
    unanswerable: int = 0       # recorded commands whose input sample is not in the recording

    @property
    def identical(self) -> bool:
        """
        Return whether every replayable recorded command was recomputed exactly.

        Commands answering a sample the recorder never received (a best-effort drop, or the
        moments before its subscription matched) cannot be replayed and are only counted; had
        the controller's state depended on that sample, the later commands would differ.
        """
        return (self.matched > 0 and self.recorded_only == 0 and self.phase_mismatches == 0
                and all(c.differing == 0 for c in self.channels))


def stamp_ns(stamp: object) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_seconds(stamp: object) -> float:
    """Return the controller time of a stamp, the way the controller node computes it."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def topic_names(namespace: str = '') -> Dict[str, str]:
    """Return the fully qualified topics of the replay under a namespace."""
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return {key: f'{prefix}/{key}' for key in ('joint_states', 'phase', 'stim/command')}


def load_session(path: str, namespace: str = '') -> Session:
    """Decode the joint_states, phase and stim/command topics of a complete recording."""
    names = topic_names(namespace)
    samples: List[Sample] = []
    phases: List[PhaseChange] = []
    commands: List[Command] = []
    for topic, log_ns, msg in bag_reader.iter_decoded(path, topics=list(names.values())):
        if topic == names['joint_states']:
            samples.append(Sample(
                log_ns, stamp_ns(msg.header.stamp), stamp_seconds(msg.header.stamp),
                dict(zip(msg.name, (float(v) for v in msg.position))),
                dict(zip(msg.name, (float(v) for v in msg.velocity)))))
        elif topic == names['phase']:
            phases.append(PhaseChange(log_ns, int(msg.phase), int(msg.previous_phase)))
        else:
            commands.append(Command(log_ns, stamp_ns(msg.header.stamp), int(msg.phase),
                                    str(msg.source), _float32(msg.pulse_width_us),
                                    _float32(msg.current_ma)))
    samples.sort(key=lambda s: s.stamp_ns)     # stable: equal stamps keep arrival order
    return Session(samples, phases, commands, bag_reader.read_metadata(path))


def _float32(values: Sequence[float]) -> np.ndarray:
    """Return 8 values as float32, as the message stores them."""
    array = np.asarray(values, dtype=np.float32)
    if array.shape != (NUM_CHANNELS,):
        raise ValueError(f'expected {NUM_CHANNELS} channel values, got shape {array.shape}')
    return array


def _previous_phase(phases: Sequence[PhaseChange], phase: int, log_ns: int) -> int:
    """Return previous_phase of the last recorded entry into ``phase`` before ``log_ns``."""
    before = [p for p in phases if p.phase == phase and p.log_ns <= log_ns]
    candidates = before or [p for p in phases if p.phase == phase]
    return candidates[-1].previous_phase if candidates else phase


class _PhaseFeed:
    """
    Tell the controller the recorded phases, in order, as the controller node saw them.

    Every phase message recorded before the command of a sample is applied in order (so a phase
    passed through between two samples still makes its hand-over), up to the last entry into
    the phase the command names; if the recording's arrival order disagrees, the command's
    phase wins, since it is the phase the controller node actually ran.
    """

    def __init__(self, phases: Sequence[PhaseChange], set_phase) -> None:
        self._phases = sorted(phases, key=lambda p: p.log_ns)
        self._next = 0
        self._set_phase = set_phase
        self.current: Optional[Tuple[int, int]] = None

    def _apply(self, wanted: Tuple[int, int]) -> None:
        if wanted != self.current:
            if self._set_phase is not None:
                self._set_phase(*wanted)
            self.current = wanted

    def for_command(self, command: Command) -> None:
        """Bring the phase to the one ``command`` was computed in."""
        end = self._next
        while end < len(self._phases) and self._phases[end].log_ns <= command.log_ns:
            end += 1
        entries = [i for i in range(self._next, end) if self._phases[i].phase == command.phase]
        if entries:
            # Messages after the last entry into the command's phase reached the controller
            # node after this sample: they stay pending for the next one.
            for change in self._phases[self._next:entries[-1] + 1]:
                self._apply((change.phase, change.previous_phase))
            self._next = entries[-1] + 1
        if self.current is None or self.current[0] != command.phase:
            self._apply((command.phase,
                         _previous_phase(self._phases, command.phase, command.log_ns)))

    def for_arrival(self, log_ns: int) -> None:
        """Apply every phase message recorded up to ``log_ns`` (no command to go by)."""
        while self._next < len(self._phases) and self._phases[self._next].log_ns <= log_ns:
            change = self._phases[self._next]
            self._apply((change.phase, change.previous_phase))
            self._next += 1


def replay(session: Session, controller: object, all_samples: bool = False) -> List[Command]:
    """
    Run the controller over the session's samples and return the recomputed commands.

    By default only the samples that a recorded command answers are stepped (what the live
    controller node processed: samples it rejected or never received are skipped). With
    ``all_samples`` (or a recording without commands) every sample is stepped; samples without
    a recorded command take the phase of the phase topic at their arrival.
    """
    answered = {c.stamp_ns: c for c in session.commands}
    step_all = all_samples or not answered
    name = str(getattr(controller, 'name', type(controller).__name__))
    controller.reset()
    feed = _PhaseFeed(session.phases, getattr(controller, 'set_phase', None))
    recomputed: List[Command] = []
    for sample in session.samples:
        recorded = answered.get(sample.stamp_ns)
        if recorded is None and not step_all:
            continue
        if recorded is not None:
            feed.for_command(recorded)
        else:
            feed.for_arrival(sample.log_ns)
        pulse_width, current_ma = controller.step(sample.t_s, sample.angles, sample.velocities)
        phase = feed.current[0] if feed.current else int(getattr(controller, 'phase', 0))
        recomputed.append(Command(
            recorded.log_ns if recorded is not None else sample.log_ns, sample.stamp_ns, phase,
            name, _float32(pulse_width), _float32(current_ma)))
    return recomputed


def compare(recorded: Sequence[Command], recomputed: Sequence[Command],
            sample_stamps: Optional[Set[int]] = None) -> Comparison:
    """
    Match commands by header stamp and measure the differences per channel.

    ``sample_stamps`` (the stamps of the recorded samples) separates the recorded commands that
    could not be replayed, for want of their input, from those the replay failed to produce.
    """
    by_stamp = {c.stamp_ns: c for c in recomputed}
    pairs = [(r, by_stamp[r.stamp_ns]) for r in recorded if r.stamp_ns in by_stamp]
    recorded_stamps = {r.stamp_ns for r in recorded}
    unanswerable = 0 if sample_stamps is None else sum(
        1 for r in recorded if r.stamp_ns not in sample_stamps)
    channels = []
    for index in range(NUM_CHANNELS):
        width = np.array([float(n.pulse_width_us[index]) - float(r.pulse_width_us[index])
                          for r, n in pairs])
        amps = np.array([float(n.current_ma[index]) - float(r.current_ma[index])
                         for r, n in pairs])
        differing = int(np.count_nonzero((width != 0.0) | (amps != 0.0))) if pairs else 0
        channels.append(ChannelDifference(
            index + 1,
            float(np.max(np.abs(width))) if pairs else 0.0,
            float(np.max(np.abs(amps))) if pairs else 0.0,
            float(np.sqrt(np.mean(width ** 2))) if pairs else 0.0,
            differing))
    return Comparison(
        matched=len(pairs),
        recorded_only=len(recorded) - len(pairs) - unanswerable,
        unanswerable=unanswerable,
        recomputed_only=sum(1 for c in recomputed if c.stamp_ns not in recorded_stamps),
        phase_mismatches=sum(1 for r, n in pairs if r.phase != n.phase),
        channels=channels)


def format_comparison(comparison: Comparison) -> str:
    """Return the per-channel difference table of a comparison, for people."""
    lines = [f'matched commands: {comparison.matched}, recorded only: '
             f'{comparison.recorded_only}, recomputed only: {comparison.recomputed_only}, '
             f'phase mismatches: {comparison.phase_mismatches}, without recorded input: '
             f'{comparison.unanswerable}',
             'channel  max|dPW| us  rms dPW us  max|dI| mA  differing']
    for c in comparison.channels:
        lines.append(f'{c.channel:7d}  {c.max_abs_pulse_width_us:11.3f}  '
                     f'{c.rms_pulse_width_us:10.3f}  {c.max_abs_current_ma:10.3f}  '
                     f'{c.differing:9d}')
    lines.append('IDENTICAL to the recorded commands' if comparison.identical
                 else 'DIFFERENT from the recorded commands')
    return '\n'.join(lines)


def command_fields(command: Command, sequence: int) -> Mapping[str, object]:
    """Return a recomputed command as the fields of fes_msgs/StimulationCommand (for CDR)."""
    return {
        'header': {'stamp': {'sec': command.stamp_ns // 1_000_000_000,
                             'nanosec': command.stamp_ns % 1_000_000_000}, 'frame_id': ''},
        'source': command.source, 'phase': command.phase, 'sequence': sequence,
        'pulse_width_us': [float(v) for v in command.pulse_width_us],
        'current_ma': [float(v) for v in command.current_ma],
    }
