"""Frame-received to message-published latency statistics over a sliding window."""

from collections import deque
from typing import Dict

import numpy as np


class LatencyStats:
    """The last ``window`` latencies in seconds, with their percentiles and maximum."""

    def __init__(self, window: int = 2000) -> None:
        if window < 1:
            raise ValueError('window must be at least 1')
        self._samples: deque = deque(maxlen=window)
        self.count = 0

    def record(self, latency_s: float) -> None:
        """Add one latency."""
        self._samples.append(float(latency_s))
        self.count += 1

    def summary(self) -> Dict[str, float]:
        """Return p50, p99 and max of the window in seconds (NaN when empty) and the count."""
        if not self._samples:
            return {'p50_s': float('nan'), 'p99_s': float('nan'), 'max_s': float('nan'),
                    'count': 0.0}
        samples = np.fromiter(self._samples, dtype=float)
        return {'p50_s': float(np.percentile(samples, 50)),
                'p99_s': float(np.percentile(samples, 99)),
                'max_s': float(np.max(samples)), 'count': float(self.count)}
