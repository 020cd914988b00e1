"""
The timing of a live replay: which recorded messages are due at a given wall time.

Bag time starts at the first message's log time and advances ``rate`` times as fast as wall
time; a message is due once bag time has reached its log time. Pure (no rclpy): the bag player
node drives it from a timer and publishes what it returns.
"""

from typing import Iterable, Iterator, List, Optional, Tuple

from fes_recording.bag_reader import RawMessage


class Playback:
    """Hand out recorded messages, in log-time order, as bag time reaches them."""

    def __init__(self, messages: Iterable[RawMessage], rate: float) -> None:
        if not rate > 0.0:
            raise ValueError(f'rate must be positive, got {rate}')
        self._messages: Iterator[RawMessage] = iter(messages)
        self._next: Optional[RawMessage] = next(self._messages, None)
        self._rate = rate
        self._start_ns = self._next.log_time_ns if self._next is not None else 0
        self._wall_start_s: Optional[float] = None
        self.published = 0

    @property
    def finished(self) -> bool:
        """Return whether every message has been handed out."""
        return self._next is None

    def bag_time_ns(self, wall_s: float) -> int:
        """Return the bag time at ``wall_s`` (the first call starts the playback)."""
        if self._wall_start_s is None:
            self._wall_start_s = wall_s
        return self._start_ns + int(round((wall_s - self._wall_start_s) * self._rate * 1e9))

    def due(self, wall_s: float) -> Tuple[int, List[RawMessage]]:
        """Return the bag time now and the messages whose log time it has reached."""
        now_ns = self.bag_time_ns(wall_s)
        ready: List[RawMessage] = []
        while self._next is not None and self._next.log_time_ns <= now_ns:
            ready.append(self._next)
            self._next = next(self._messages, None)
        self.published += len(ready)
        return now_ns, ready
