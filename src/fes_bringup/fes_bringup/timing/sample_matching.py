"""
Pairing of stimulation packets with the sensor samples they answer, and the latency figures.

Plain Python. Each sample ``k`` is written at ``t_k`` with expected values (pulse widths) that
differ from those of the samples around it; each packet seen by the emulated device carries
values. A packet answers the latest sample written before it, after the last one answered,
whose expected values it carries; samples it skips are lost. A command written after sample
``k + 1`` was written is a deadline miss.
"""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional, Sequence

import numpy as np


@dataclass
class LatencyFigures:
    """Latency summary of one run, seconds."""

    samples: int
    answered: int
    lost: int
    deadline_misses: int
    p50_s: float
    p99_s: float
    max_s: float

    def row(self) -> str:
        """Return the figures as a table row in milliseconds."""
        ms = 1e3
        return (f'{self.p50_s * ms:8.3f} {self.p99_s * ms:8.3f} {self.max_s * ms:8.3f} '
                f'{self.deadline_misses:6d} {self.answered:6d}/{self.samples:<6d}')


@dataclass
class SampleMatcher:
    """Pair packets (time, value) with samples (time, expected value) as described above."""

    tolerance: float = 0.5
    sample_times: List[float] = field(default_factory=list)
    expected: List[Sequence[float]] = field(default_factory=list)
    answers: Dict[int, float] = field(default_factory=dict)
    unmatched_packets: int = 0
    _next: int = 0

    def add_sample(self, t_s: float, expected_values: Sequence[float]) -> int:
        """Record sample k written at ``t_s``; return k."""
        self.expected.append(tuple(expected_values))
        self.sample_times.append(t_s)
        return len(self.sample_times) - 1

    def _carries(self, k: int, values: Sequence[float]) -> bool:
        return len(values) == len(self.expected[k]) and all(
            abs(e - v) <= self.tolerance for e, v in zip(self.expected[k], values))

    def add_packet(self, t_s: float, values: Sequence[float]) -> Optional[int]:
        """Pair a packet seen at ``t_s``; return the sample it answers, or None."""
        answered = None
        for k in range(self._next, len(self.sample_times)):
            if self.sample_times[k] > t_s:
                break
            if self._carries(k, values):
                answered = k
        if answered is None:
            self.unmatched_packets += 1
            return None
        self.answers[answered] = t_s
        self._next = answered + 1
        return answered

    def figures(self, first: int = 0, last: Optional[int] = None) -> LatencyFigures:
        """Summarise samples ``first`` .. ``last - 1`` (default: all but the last one)."""
        end = len(self.sample_times) - 1 if last is None else last
        latencies: List[float] = []
        misses = 0
        for k in range(first, end):
            answer = self.answers.get(k)
            if answer is None:
                continue
            latencies.append(answer - self.sample_times[k])
            if k + 1 < len(self.sample_times) and answer > self.sample_times[k + 1]:
                misses += 1
        return summarise(latencies, end - first, misses)


def summarise(latencies: Sequence[float], samples: int, misses: int) -> LatencyFigures:
    """Return p50, p99 and max of ``latencies`` (NaN when empty) with the counts."""
    if len(latencies) == 0:
        nan = math.nan
        return LatencyFigures(samples, 0, samples, misses, nan, nan, nan)
    values = np.asarray(latencies, dtype=float)
    return LatencyFigures(samples, len(values), samples - len(values), misses,
                          float(np.percentile(values, 50)), float(np.percentile(values, 99)),
                          float(values.max()))
