"""Reconnection delays with exponential back-off, for every link that reopens a port."""


class Backoff:
    """Reconnection delays: ``initial_s``, doubled after every failure up to ``maximum_s``."""

    def __init__(self, initial_s: float, maximum_s: float) -> None:
        if not 0.0 < initial_s <= maximum_s:
            raise ValueError(f'need 0 < initial ({initial_s}) <= maximum ({maximum_s})')
        self._initial = initial_s
        self._maximum = maximum_s
        self._next = initial_s

    def next_delay(self) -> float:
        """Return the delay before the next attempt, and lengthen the one after it."""
        delay = self._next
        self._next = min(self._maximum, self._next * 2.0)
        return delay

    def reset(self) -> None:
        """Start again from the initial delay (after a successful connection)."""
        self._next = self._initial
