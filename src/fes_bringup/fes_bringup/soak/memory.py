"""
Resident memory per node over a soak, and whether any grows without bound.

Plain Python. A node's memory grows without bound when, after the warm-up, its RSS at the end
exceeds the start by more than ``GROWTH_ALLOWANCE`` (fraction) and ``GROWTH_FLOOR_BYTES``, AND
the least-squares slope over the second half of the run is still positive beyond
``SLOPE_LIMIT_BYTES_S``: a step that levels off (caches, DDS history filling) is not a leak, a
steady climb is. Limits chosen: a 30-minute session leaking 1 MiB/min would be flagged.
"""

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import numpy as np

GROWTH_ALLOWANCE = 0.25
GROWTH_FLOOR_BYTES = 16 * 2 ** 20
SLOPE_LIMIT_BYTES_S = 2 ** 20 / 60.0


@dataclass
class MemoryTrace:
    """RSS samples of one node (one process; a restarted node starts a new trace)."""

    name: str
    samples: List[Tuple[float, int]] = field(default_factory=list)

    def add(self, t_s: float, rss: Optional[int]) -> None:
        """Record one sample (None: the process is gone, ignored)."""
        if rss is not None:
            self.samples.append((t_s, rss))

    def start_end(self, warmup_s: float) -> Tuple[int, int]:
        """Return the RSS at the first sample after the warm-up, and at the last."""
        t0 = self.samples[0][0]
        after = [rss for t, rss in self.samples if t >= t0 + warmup_s] or \
            [self.samples[-1][1]]
        return after[0], self.samples[-1][1]

    def slope_second_half(self) -> float:
        """Return the least-squares RSS slope over the second half of the samples, bytes/s."""
        half = self.samples[len(self.samples) // 2:]
        if len(half) < 3:
            return 0.0
        t = np.array([s[0] for s in half])
        rss = np.array([s[1] for s in half], dtype=float)
        if t[-1] - t[0] <= 0.0:
            return 0.0
        return float(np.polyfit(t - t[0], rss, 1)[0])

    def grows_without_bound(self, warmup_s: float) -> bool:
        """Apply the rule of the module docstring."""
        if len(self.samples) < 3:
            return False
        start, end = self.start_end(warmup_s)
        grown = end - start > max(GROWTH_ALLOWANCE * start, GROWTH_FLOOR_BYTES)
        return grown and self.slope_second_half() > SLOPE_LIMIT_BYTES_S


def summary(traces: Dict[str, MemoryTrace], warmup_s: float) -> List[str]:
    """Return one line per node: start and end RSS, slope, verdict."""
    lines = []
    for name, trace in traces.items():
        if not trace.samples:
            lines.append(f'  {name:24s} no samples')
            continue
        start, end = trace.start_end(warmup_s)
        verdict = 'GROWS' if trace.grows_without_bound(warmup_s) else 'bounded'
        lines.append(f'  {name:24s} {start / 2 ** 20:7.1f} MiB -> {end / 2 ** 20:7.1f} MiB '
                     f'(slope {trace.slope_second_half() * 60 / 2 ** 20:+.2f} MiB/min) '
                     f'{verdict}')
    return lines
