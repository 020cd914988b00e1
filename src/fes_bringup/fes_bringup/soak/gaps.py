"""
Gaps in a recorded stream, other than those the soak injected, and messages lost.

Plain Python. A recording gap is a run of messages published but not recorded: sequence numbers
(AcquisitionFrame.sequence, StimulationCommand.sequence per source) missing from the file. It is
excused when it overlaps an injected fault window (board unplugged, controller dead). The
sequences also tell how many messages were published, to compare with those recorded. Stalls
of a stream (an interval between consecutive messages longer than ``max_gap_s``) are found
too: they show the publisher paused (a loaded machine), not that the recording lost anything.
"""

from dataclasses import dataclass
from typing import Dict, Iterable, List, Sequence, Tuple


@dataclass
class Gap:
    """One interval without messages."""

    topic: str
    start_s: float
    end_s: float
    missing: int = 0      # messages published in it and not recorded (sequence gaps)

    @property
    def length_s(self) -> float:
        """Return the gap's length, s."""
        return self.end_s - self.start_s


def find_gaps(topic: str, times_s: Sequence[float], max_gap_s: float) -> List[Gap]:
    """Return the gaps longer than ``max_gap_s`` between sorted message times."""
    ordered = sorted(times_s)
    return [Gap(topic, a, b) for a, b in zip(ordered, ordered[1:]) if b - a > max_gap_s]


def unexcused(gaps: Iterable[Gap], windows: Sequence[Tuple[float, float]]) -> List[Gap]:
    """Return the gaps that overlap none of the injected windows (start, end)."""
    return [gap for gap in gaps
            if not any(gap.start_s < end and gap.end_s > start for start, end in windows)]


def published_from_sequences(sequences: Iterable[Tuple[str, int]]) -> Dict[str, int]:
    """
    Return the messages published per key from the recorded (key, sequence) pairs.

    A key's sequence counts up by one per message; a restart (a smaller sequence) starts a new
    run. Published = the sum over runs of last - first + 1 (lost at the very end of a run are not
    seen).
    """
    runs: Dict[str, List[List[int]]] = {}
    for key, sequence in sequences:
        key_runs = runs.setdefault(key, [])
        if key_runs and sequence > key_runs[-1][1]:
            key_runs[-1][1] = sequence
        else:
            key_runs.append([sequence, sequence])
    return {key: sum(last - first + 1 for first, last in key_runs)
            for key, key_runs in runs.items()}


def sequence_gaps(topic: str, items: Sequence[Tuple[float, int]]) -> List[Gap]:
    """
    Return the runs of sequence numbers missing from a recorded topic, located in time.

    ``items`` are (log time, sequence) in recording order. A jump of more than one is a gap
    between the two messages' times; a smaller sequence is a restart of the publisher, no gap.
    """
    return [Gap(topic, t_a, t_b, b - a - 1)
            for (t_a, a), (t_b, b) in zip(items, items[1:]) if b > a + 1]
