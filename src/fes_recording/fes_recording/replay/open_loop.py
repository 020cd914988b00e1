"""
Offline replay: a recorded session's sensor stream through any controller, and the differences.

The controller follows the duck-typed API of docs/contracts.md (``reset()``, ``step(t_s, angles,
velocities) -> (pulse_width_us[8], current_ma[8])``, optional ``name``); if it has
``set_phase(phase, previous_phase[, stimulator_blocked])`` (as the phase switch of the controller
node does), it is told the recorded phase and stimulator state. To reproduce the recorded
commands exactly, the replay does what the controller node did, in the order it did it:

- each recorded command outside FAULT answers the joint_states sample with its header stamp:
  that sample is stepped, with ``t_s = stamp.sec + 1e-9 * stamp.nanosec`` (when several samples
  share a stamp, as a stalled real-time graph can send them, the k-th command of a stamp
  answers the k-th sample of it to arrive);
- each recorded command in FAULT came from the node's timer, which steps the fallback with the
  time of its stamp and no knee signals (NaN);
- before each step, the recorded ``phase`` messages (the phase the command names wins, see
  _InputFeed) and ``stim/state`` messages that reached the recorder before the command are
  applied in order; a stimulator fault or e-stop (``stimulator_blocked``) selects zero in FAULT.

Decoding reads only these four topics, and decodes each topic's messages together
(fes_recording.cdr_columns).
"""

import collections
import dataclasses
import math
from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from fes_common.contract import FAULT, NUM_CHANNELS, SITTING
from fes_msgs.msg import StimulatorState
from fes_recording import bag_reader
from fes_recording.cdr_columns import decode_stacks
import numpy as np

# What the controller node reads of each topic.
FIELDS = {
    'joint_states': ('header.stamp.sec', 'header.stamp.nanosec', 'name', 'position',
                     'velocity'),
    'phase': ('phase', 'previous_phase'),
    'stim/command': ('header.stamp.sec', 'header.stamp.nanosec', 'phase', 'source',
                     'pulse_width_us', 'current_ma'),
    'stim/state': ('device_state', 'envelope_state'),
}
# The knee signals of a FAULT fallback step (the controller node's timer passes none).
NO_KNEES = {'knee_left': math.nan, 'knee_right': math.nan}


def stimulator_blocked(device_state: np.ndarray, envelope_state: np.ndarray) -> np.ndarray:
    """Return where the stimulator's state makes the controller command zero (faulted, e-stop)."""
    return (device_state == StimulatorState.DEVICE_FAULT) | np.isin(
        envelope_state, (StimulatorState.ENVELOPE_FAULT, StimulatorState.ENVELOPE_ESTOP))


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
class StimulatorChange:
    """A stim/state message after which the stimulator blocks output, or no longer does."""

    log_ns: int
    blocked: bool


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
    stimulator: List[StimulatorChange] = dataclasses.field(default_factory=list)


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
    # recorded commands of a stamp that more recorded samples share than commands answer it:
    # which of them the controller answered is not known (a stalled real-time graph)
    ambiguous: int = 0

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


def topic_names(namespace: str = '') -> Dict[str, str]:
    """Return the fully qualified topics of the replay under a namespace."""
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return {key: f'{prefix}/{key}' for key in FIELDS}


def _columns(recording: bag_reader.Recording, channels: Mapping[str, bag_reader.TopicInfo],
             topic: str, key: str, block: bag_reader.TopicBlock) -> Dict[str, object]:
    info = channels[topic]
    if info.schema_text is None:
        raise bag_reader.BagError(f'{recording.path}: {topic} was recorded without a schema')
    return decode_stacks(info.schema_text, info.type_name, block.count, block.stacks,
                         FIELDS[key])


def _stamps(columns: Mapping[str, object]) -> Tuple[List[int], np.ndarray]:
    """Return the header stamps as integer ns and as the controller node's float seconds."""
    sec = columns['header.stamp.sec'].astype(np.int64)
    nanosec = columns['header.stamp.nanosec'].astype(np.int64)
    seconds = sec.astype(np.float64) + nanosec.astype(np.float64) * 1e-9
    return (sec * 1_000_000_000 + nanosec).tolist(), seconds


def load_session(path: str, namespace: str = '') -> Session:
    """Decode the joint_states, phase, stim/command and stim/state topics of a recording."""
    names = topic_names(namespace)
    with bag_reader.Recording(path) as recording:
        channels = recording.channels()
        present = {key: topic for key, topic in names.items() if topic in channels}
        read = recording.topic_blocks(list(present.values()))
        blocks = {key: read[topic] for key, topic in present.items()}
        metadata = recording.metadata()
        columns = {key: _columns(recording, channels, names[key], key, block)
                   for key, block in blocks.items() if block.count}
    logs = {key: blocks[key].log_ns.tolist() for key in columns}
    samples: List[Sample] = []
    if 'joint_states' in columns:
        joints = columns['joint_states']
        stamps, seconds = _stamps(joints)
        for log_ns, stamp, t_s, names_, position, velocity in zip(
                logs['joint_states'], stamps, seconds.tolist(), joints['name'],
                _rows(joints['position']), _rows(joints['velocity'])):
            samples.append(Sample(log_ns, stamp, t_s, dict(zip(names_, position)),
                                  dict(zip(names_, velocity))))
        samples.sort(key=lambda s: s.stamp_ns)     # stable: equal stamps keep arrival order
    phases = []
    if 'phase' in columns:
        phases = [PhaseChange(log_ns, phase, previous) for log_ns, phase, previous in zip(
            logs['phase'], columns['phase']['phase'].tolist(),
            columns['phase']['previous_phase'].tolist())]
    commands = []
    if 'stim/command' in columns:
        recorded = columns['stim/command']
        widths = _channels(recorded['pulse_width_us'], 'pulse_width_us')
        currents = _channels(recorded['current_ma'], 'current_ma')
        stamps, _ = _stamps(recorded)
        commands = [Command(log_ns, stamp, phase, source, width, current)
                    for log_ns, stamp, phase, source, width, current in zip(
                        logs['stim/command'], stamps, recorded['phase'].tolist(),
                        recorded['source'], widths, currents)]
    stimulator = []
    if 'stim/state' in columns:
        state = columns['stim/state']
        blocked = stimulator_blocked(state['device_state'], state['envelope_state'])
        # The controller node starts unblocked and acts on changes only.
        changed = np.flatnonzero(blocked != np.concatenate(([False], blocked[:-1])))
        stimulator = [StimulatorChange(logs['stim/state'][i], bool(blocked[i]))
                      for i in changed.tolist()]
    return Session(samples, phases, commands, metadata, stimulator)


def _rows(column: object) -> List[List[float]]:
    """Return a numeric column's rows as lists of Python floats."""
    if isinstance(column, np.ndarray):
        return column.tolist()
    return [np.asarray(row).tolist() for row in column]


def _channels(rows: object, name: str) -> np.ndarray:
    """Return 8 values per command as float32 (as the message stores them), one row each."""
    try:
        array = np.asarray(rows, dtype=np.float32)
    except ValueError:          # rows of different lengths
        array = np.zeros(0)
    if array.ndim != 2 or array.shape[1] != NUM_CHANNELS:
        raise ValueError(f'{name} must hold {NUM_CHANNELS} values per command')
    return array


def _previous_phase(phases: Sequence[PhaseChange], phase: int, log_ns: int) -> int:
    """Return previous_phase of the last recorded entry into ``phase`` before ``log_ns``."""
    before = [p for p in phases if p.phase == phase and p.log_ns <= log_ns]
    candidates = before or [p for p in phases if p.phase == phase]
    return candidates[-1].previous_phase if candidates else phase


class _InputFeed:
    """
    Tell the controller the recorded phases and stimulator states, as the controller node saw them.

    Before a command, every phase message recorded before it is applied in order (so a phase
    passed through between two samples still makes its hand-over), up to the last entry into
    the phase the command names; if the recording's arrival order disagrees, the command's
    phase wins, since it is the phase the controller node actually ran. Stimulator changes
    recorded before the command are applied in their order among those phase messages; like
    the controller node, the controller is told the phase again whenever one changes whether
    the stimulator blocks output.
    """

    def __init__(self, session: Session, set_phase) -> None:
        self._phases = sorted(session.phases, key=lambda p: p.log_ns)
        self._stimulator = session.stimulator
        self._next = 0
        self._next_stimulator = 0
        self._set_phase = set_phase
        self._takes_blocked = _takes_blocked(set_phase)
        self.current: Optional[Tuple[int, int]] = None
        self.blocked = False

    def _tell(self) -> None:
        if self._set_phase is None:
            return
        phase, previous = self.current if self.current else (SITTING, SITTING)
        if self._takes_blocked:
            self._set_phase(phase, previous, stimulator_blocked=self.blocked)
        else:
            self._set_phase(phase, previous)

    def _apply(self, wanted: Tuple[int, int]) -> None:
        if wanted != self.current:
            self.current = wanted
            self._tell()

    def _stimulator_until(self, log_ns: int) -> None:
        while self._next_stimulator < len(self._stimulator) and \
                self._stimulator[self._next_stimulator].log_ns <= log_ns:
            blocked = self._stimulator[self._next_stimulator].blocked
            self._next_stimulator += 1
            if blocked != self.blocked:
                self.blocked = blocked
                self._tell()

    def _phase_change(self, index: int) -> None:
        change = self._phases[index]
        self._stimulator_until(change.log_ns)
        self._apply((change.phase, change.previous_phase))

    def for_command(self, command: Command) -> None:
        """Bring phase and stimulator state to those ``command`` was computed with."""
        end = self._next
        while end < len(self._phases) and self._phases[end].log_ns <= command.log_ns:
            end += 1
        entries = [i for i in range(self._next, end) if self._phases[i].phase == command.phase]
        if entries:
            # Messages after the last entry into the command's phase reached the controller
            # node after this sample: they stay pending for the next one.
            for index in range(self._next, entries[-1] + 1):
                self._phase_change(index)
            self._next = entries[-1] + 1
        self._stimulator_until(command.log_ns)
        if self.current is None or self.current[0] != command.phase:
            self._apply((command.phase,
                         _previous_phase(self._phases, command.phase, command.log_ns)))

    def for_arrival(self, log_ns: int) -> None:
        """Apply every message recorded up to ``log_ns`` (no command to go by)."""
        while self._next < len(self._phases) and self._phases[self._next].log_ns <= log_ns:
            self._phase_change(self._next)
            self._next += 1
        self._stimulator_until(log_ns)


def _takes_blocked(set_phase) -> bool:
    """Return whether a controller's set_phase takes ``stimulator_blocked``."""
    if set_phase is None:
        return False
    import inspect
    try:
        return 'stimulator_blocked' in inspect.signature(set_phase).parameters
    except (TypeError, ValueError):
        return False


def replay(session: Session, controller: object, all_samples: bool = False) -> List[Command]:
    """
    Run the controller over the session's inputs and return the recomputed commands.

    By default only what the controller node stepped is stepped: the samples that a recorded
    command answers, and its FAULT timer ticks (samples it rejected or never received are
    skipped). With ``all_samples`` (or a recording without commands) every sample outside
    FAULT is stepped too; samples without a recorded command take the phase and stimulator
    state of the messages recorded before their arrival.
    """
    by_stamp: Dict[int, List[Sample]] = {}
    for sample in session.samples:          # in stamp order, equal stamps in arrival order
        by_stamp.setdefault(sample.stamp_ns, []).append(sample)
    used: Dict[int, int] = {}
    steps: List[Tuple[int, int, object, Optional[Sample]]] = []     # (log, order, cause, input)
    for order, command in enumerate(session.commands):
        if command.phase == FAULT:
            steps.append((command.log_ns, order, command, None))
            continue
        taken = used.get(command.stamp_ns, 0)
        candidates = by_stamp.get(command.stamp_ns, [])
        if taken < len(candidates):
            used[command.stamp_ns] = taken + 1
            steps.append((command.log_ns, order, command, candidates[taken]))
    if all_samples or not session.commands:
        for stamp, candidates in by_stamp.items():
            steps.extend((s.log_ns, -1, s, s) for s in candidates[used.get(stamp, 0):])
    steps.sort(key=lambda step: (step[0], step[1]))
    name = str(getattr(controller, 'name', type(controller).__name__))
    controller.reset()
    feed = _InputFeed(session, getattr(controller, 'set_phase', None))
    step = controller.step
    done: List[Tuple[int, int, int]] = []     # (log time, stamp, phase) of each step
    widths: List[Sequence[float]] = []
    currents: List[Sequence[float]] = []
    for log_ns, _, item, sample in steps:
        if isinstance(item, Command):
            feed.for_command(item)
            if sample is None:
                pulse_width, current_ma = step(item.stamp_ns * 1e-9, NO_KNEES, NO_KNEES)
            else:
                pulse_width, current_ma = step(sample.t_s, sample.angles, sample.velocities)
        else:
            feed.for_arrival(log_ns)
            if feed.current is not None and feed.current[0] == FAULT:
                continue            # the controller node does not step samples in FAULT
            pulse_width, current_ma = step(item.t_s, item.angles, item.velocities)
        phase = feed.current[0] if feed.current else int(getattr(controller, 'phase', 0))
        done.append((log_ns, item.stamp_ns, phase))
        widths.append(pulse_width)
        currents.append(current_ma)
    widths_32 = _channels(widths, 'pulse_width_us') if done else widths
    currents_32 = _channels(currents, 'current_ma') if done else currents
    return [Command(log_ns, stamp, phase, name, width, current) for (log_ns, stamp, phase),
            width, current in zip(done, widths_32, currents_32)]


def _keys(commands: Sequence[Command]) -> List[Tuple[int, bool, int]]:
    """
    Return each command's identity: stamp, whether from the FAULT timer, occurrence.

    The occurrence counts the commands of that stamp and kind before it.
    """
    seen: Dict[Tuple[int, bool], int] = {}
    keys = []
    for command in commands:
        kind = (command.stamp_ns, command.phase == FAULT)
        seen[kind] = seen.get(kind, -1) + 1
        keys.append(kind + (seen[kind],))
    return keys


def compare(recorded: Sequence[Command], recomputed: Sequence[Command],
            sample_stamps: Optional[Iterable[int]] = None) -> Comparison:
    """
    Match commands by header stamp and measure the differences per channel.

    ``sample_stamps`` (the stamps of the recorded samples, each as often as it was recorded)
    separates the recorded commands that could not be replayed, for want of their input, from
    those the replay failed to produce. FAULT timer commands need no sample.
    """
    by_key = dict(zip(_keys(recomputed), recomputed))
    recorded_keys = _keys(recorded)
    pairs = [(r, by_key[k]) for r, k in zip(recorded, recorded_keys) if k in by_key]
    unanswerable = ambiguous = 0
    if sample_stamps is not None:
        available = collections.Counter(sample_stamps)
        answering = collections.Counter(stamp for stamp, timer, _ in recorded_keys if not timer)
        unanswerable = sum(1 for stamp, timer, index in recorded_keys
                           if not timer and index >= available[stamp])
        ambiguous = sum(n for stamp, n in answering.items() if available[stamp] > n)
    width = amps = np.zeros((1, NUM_CHANNELS))
    if pairs:
        def stacked(field: str, side: int) -> np.ndarray:
            return np.stack([getattr(pair[side], field) for pair in pairs]).astype(np.float64)
        width = stacked('pulse_width_us', 1) - stacked('pulse_width_us', 0)
        amps = stacked('current_ma', 1) - stacked('current_ma', 0)
    widest = np.max(np.abs(width), axis=0)
    highest = np.max(np.abs(amps), axis=0)
    rms = np.sqrt(np.mean(width ** 2, axis=0))
    differing = np.count_nonzero((width != 0.0) | (amps != 0.0), axis=0) if pairs else \
        np.zeros(NUM_CHANNELS, int)
    channels = [ChannelDifference(index + 1, float(widest[index]), float(highest[index]),
                                  float(rms[index]), int(differing[index]))
                for index in range(NUM_CHANNELS)]
    return Comparison(
        matched=len(pairs),
        recorded_only=len(recorded) - len(pairs) - unanswerable,
        unanswerable=unanswerable,
        recomputed_only=len(recomputed) - len(pairs),
        ambiguous=ambiguous,
        phase_mismatches=sum(1 for r, n in pairs if r.phase != n.phase),
        channels=channels)


def format_comparison(comparison: Comparison) -> str:
    """Return the per-channel difference table of a comparison, for people."""
    lines = [f'matched commands: {comparison.matched}, recorded only: '
             f'{comparison.recorded_only}, recomputed only: {comparison.recomputed_only}, '
             f'phase mismatches: {comparison.phase_mismatches}, without recorded input: '
             f'{comparison.unanswerable}']
    if comparison.ambiguous:
        lines.append(f'{comparison.ambiguous} commands answer a stamp that more recorded samples '
                     'share: which of them the controller node answered is not known, so a '
                     'stateful controller may replay differently from there on')
    lines.append('channel  max|dPW| us  rms dPW us  max|dI| mA  differing')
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
