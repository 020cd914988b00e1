"""
The stimulator device played on a pseudo-terminal, timing every packet it executes.

Plain Python (threading, os, select). The protocol is fes_stimulator's emulated device
(``device_emulator.make_device``); this class only moves bytes between it and the pty master,
and records, for each delivery the device makes, the time the bytes were read.
"""

import os
import select
import threading
import time
from typing import Callable, List, Optional, Tuple

from fes_common.pty_link import PtyLink
from fes_stimulator.device_emulator import make_device

# Poll period of the device's own output (Init until InitAck, late acks): well under its 500 ms
# Init period (docs/protocols.md).
POLL_S = 0.01


class TimedReader:
    """Read a pty master in a thread; hand each chunk and its read time to ``on_bytes``."""

    def __init__(self, endpoint: PtyLink,
                 on_bytes: Callable[[bytes, float], bytes],
                 on_idle: Optional[Callable[[float], bytes]] = None) -> None:
        self.endpoint = endpoint
        self._on_bytes = on_bytes
        self._on_idle = on_idle
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f'pty {endpoint.link}',
                                        daemon=True)
        self.errors = 0

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the pty."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.endpoint.close()

    def _write(self, data: bytes) -> None:
        if data:
            try:
                os.write(self.endpoint.master, data)
            except OSError:
                self.errors += 1

    def _run(self) -> None:
        fd = self.endpoint.master
        last_idle = 0.0
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], POLL_S)
            now = time.perf_counter()
            if ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    # No slave open yet (EIO on a pty master): wait for the node to open it.
                    self._stop.wait(POLL_S)
                    data = b''
                if data:
                    self._write(self._on_bytes(data, now))
            if self._on_idle is not None and now - last_idle >= POLL_S:
                last_idle = now
                self._write(self._on_idle(now))


class TimedDevice:
    """The emulated stimulator on a pty: (read time, delivered pulse widths) per delivery."""

    def __init__(self, link: str, protocol: str = 'sciencemode2') -> None:
        self.device = make_device(protocol, time.perf_counter())
        self.deliveries: List[Tuple[float, List[float]]] = []
        self.on_delivery: Optional[Callable[[float, List[float]], None]] = None
        self._lock = threading.Lock()
        self.reader = TimedReader(PtyLink(link), self._receive, self._poll)

    def _receive(self, data: bytes, now: float) -> bytes:
        with self._lock:
            reply = self.device.receive(data, now)
            for delivery in self.device.pop_deliveries():
                self.deliveries.append((now, list(delivery.pulse_width_us)))
                if self.on_delivery is not None:
                    self.on_delivery(now, list(delivery.pulse_width_us))
        return reply

    def _poll(self, now: float) -> bytes:
        with self._lock:
            return self.device.poll(now)

    def start(self) -> None:
        """Start answering the host."""
        self.reader.start()

    def stop(self) -> None:
        """Stop and close the pty."""
        self.reader.stop()
