"""
An emulated RehaStim on a pseudo-terminal, served by a plain thread (the wire as a device sees it).

No ROS (``emulator_node`` is the ROS node of the same device): benchmarks and tests use it where
the device's own view must not depend on DDS. Every delivery is recorded with the monotonic and
wall time at which the device read the packet.
"""

import os
import select
import threading
import time
from typing import List, Tuple

from fes_common.pty_link import PtyLink
from fes_stimulator.device_emulator import Delivery, make_device

WRITE_GIVE_UP_S = 1.0      # a host that reads nothing for this long loses the device's output


class DeviceTerminal(PtyLink):
    """The device's pty; what it writes to a host that reads nothing for 1 s is lost."""

    def write(self, data: bytes) -> None:
        """Write all bytes to the host side, giving up after ``WRITE_GIVE_UP_S``."""
        view = memoryview(data)
        give_up = time.monotonic() + WRITE_GIVE_UP_S
        while view and time.monotonic() < give_up:
            try:
                view = view[os.write(self.master, view):]
            except BlockingIOError:
                select.select([], [self.master], [], 0.01)


class PtyDevice:
    """An emulated device on a pty whose slave is reachable through the symlink ``link``."""

    def __init__(self, protocol: str, link: str, realtime_priority: int = 0) -> None:
        self._pty = DeviceTerminal(link)
        self.master = self._pty.master
        self.link = link
        self.lock = threading.Lock()
        self.device = make_device(protocol, time.monotonic())
        # (monotonic s, wall s, what the device delivers after the packet)
        self.deliveries: List[Tuple[float, float, Delivery]] = []
        self.longest_loop_s = 0.0     # the longest wait of this thread (its own stalls)
        self.resets: List[float] = []  # when the device's watchdog reset it (monotonic s)
        self._running = True
        self._priority = realtime_priority
        self.scheduler = 'normal'
        self._thread = threading.Thread(target=self._serve, daemon=True, name=f'pty {link}')
        self._thread.start()

    def _serve(self) -> None:
        if self._priority > 0:       # a device is hardware: this thread should not starve
            from fes_stimulator.guardian import realtime
            self.scheduler = realtime(self._priority)
        last = time.monotonic()
        while self._running:
            ready, _, _ = select.select([self.master], [], [], 0.005)
            with self.lock:
                now, wall = time.monotonic(), time.time()
                self.longest_loop_s = max(self.longest_loop_s, now - last)
                last = now
                data = os.read(self.master, 4096) if ready else b''
                out = self.device.receive(data, now) if data else b''
                resets = self.device.watchdog_resets
                out += self.device.poll(now)
                if self.device.watchdog_resets != resets:
                    self.resets.append(now)
                if out:
                    self._pty.write(out)
                self.deliveries += [(now, wall, d) for d in self.device.pop_deliveries()]

    @property
    def delivering(self) -> List[float]:
        """Return the pulse widths the device delivers now."""
        with self.lock:
            return list(self.device.delivering.pulse_width_us)

    def close(self) -> None:
        """Stop serving and remove the pty and its link."""
        self._running = False
        self._thread.join(2.0)
        self._pty.close()
