"""
A board's serial port read in a background thread, reopened with back-off when it vanishes.

Plain Python (pyserial and threading, no rclpy): the node hands it two callbacks.
"""

import threading
import time
from typing import Callable, Optional

from fes_common.backoff import Backoff
import serial


class SerialReader:
    """
    Read ``port`` in a thread; hand every chunk of bytes with its arrival time to ``on_data``.

    ``on_link(True/False, reason)`` reports the port opening and failing. A failed open or read
    (the board unplugged, a pseudo-terminal whose master closed) closes the port and retries
    after the back-off delay; ``on_open_error(reason)`` hears every failed open (a wrong port
    must be said at once, not found later on /diagnostics); ``stop()`` ends the thread promptly.
    """

    def __init__(self, port: str, baudrate: int, on_data: Callable[[bytes, float], None],
                 on_link: Callable[[bool, str], None], backoff: Backoff,
                 read_timeout_s: float = 0.05,
                 clock: Callable[[], float] = time.monotonic,
                 on_open_error: Optional[Callable[[str], None]] = None) -> None:
        self._port = port
        self._baudrate = baudrate
        self._on_data = on_data
        self._on_link = on_link
        self._on_open_error = on_open_error
        self._backoff = backoff
        self._read_timeout = read_timeout_s
        self._clock = clock
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self.last_error = ''
        self.callback_errors = 0

    def start(self) -> None:
        """Start the reading thread."""
        self._thread = threading.Thread(target=self._run, name=f'serial {self._port}',
                                        daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Ask the thread to end and wait for it."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)

    def _open(self) -> serial.Serial:
        port = serial.Serial(self._port, self._baudrate, timeout=self._read_timeout)
        port.reset_input_buffer()   # bytes queued while nobody read are old samples
        return port

    def _deliver(self, data: bytes) -> None:
        received = self._clock()
        try:
            self._on_data(data, received)
        except Exception as error:  # noqa: B902 - a processing bug must not stop the reading
            self.callback_errors += 1
            self.last_error = f'processing: {error!r}'

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                port = self._open()
            except (serial.SerialException, OSError, ValueError) as error:
                self.last_error = f'open {self._port}: {error}'
                delay = self._backoff.next_delay()
                if self._on_open_error is not None:
                    self._on_open_error(f'{self.last_error}; retrying in {delay:.1f} s')
                self._stop.wait(delay)
                continue
            self._backoff.reset()
            self._on_link(True, f'opened {self._port}')
            try:
                while not self._stop.is_set():
                    data = port.read(max(1, port.in_waiting))
                    if data:
                        self._deliver(data)
            except (serial.SerialException, OSError) as error:
                self.last_error = f'read {self._port}: {error}'
            finally:
                port.close()
            if not self._stop.is_set():
                self._on_link(False, self.last_error)
                self._stop.wait(self._backoff.next_delay())
