"""
Log lines written by a thread of their own, so that the caller never waits on its log.

The guardian logs to the stderr it inherited from the node: a pipe or a terminal that may stop
draining (a log collector that stopped reading, a terminal under XOFF). A blocking write there
would hold its Stop and ramps. ``BackgroundLog`` queues each line (up to ``capacity``) for a
daemon thread that writes it; a line that finds the queue full, or that the file refuses
(EPIPE: nobody reads any more), is dropped and counted in ``dropped``.
"""

import collections
import os
import threading
from typing import Deque


class BackgroundLog:
    """A callable that logs a line without waiting (see the module docstring)."""

    def __init__(self, fd: int, capacity: int = 256) -> None:
        self.fd = fd
        self.capacity = capacity
        self.dropped = 0
        self._lines: Deque[bytes] = collections.deque()
        self._ready = threading.Condition()
        self._writing = False
        self._closed = False
        self._thread = threading.Thread(target=self._write_lines, daemon=True,
                                        name='guardian log')
        self._thread.start()

    def __call__(self, text: str) -> None:
        """Queue one line; drop (and count) it if ``capacity`` lines wait already."""
        with self._ready:
            if len(self._lines) >= self.capacity:
                self.dropped += 1
                return
            self._lines.append((text + '\n').encode(errors='replace'))
            self._ready.notify()

    def pending(self) -> int:
        """Return the lines queued or being written."""
        with self._ready:
            return len(self._lines) + int(self._writing)

    def close(self, timeout_s: float) -> None:
        """Let the thread write what is queued for up to ``timeout_s``, then stop it."""
        with self._ready:
            self._closed = True
            self._ready.notify()
        self._thread.join(timeout_s)

    def _write_lines(self) -> None:
        while True:
            with self._ready:
                while not self._lines and not self._closed:
                    self._ready.wait()
                if not self._lines:
                    return
                line = self._lines.popleft()
                self._writing = True
            try:
                while line:
                    line = line[os.write(self.fd, line):]
            except OSError:
                with self._ready:
                    self.dropped += 1
            with self._ready:
                self._writing = False
