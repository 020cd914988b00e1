"""
Byte links to the device: a pyserial port, and an in-process loopback to an emulated device.

The serial port is a RehaStim's, or the emulator's pseudo-terminal; the loopback serves tests,
fuzzing and benchmarks.

A transport is anything with ``write(bytes)``, ``read() -> bytes`` (non-blocking) and
``close()``; the serial one also has ``fileno()`` so the device I/O loop can wait on it.
"""

import os
import time
from typing import Callable, Optional, Protocol

from fes_common.contract import SCIENCEMODE1, SCIENCEMODE2


class Transport(Protocol):
    """A byte link to the device."""

    def write(self, data: bytes) -> None:
        """Write all bytes (or queue them); raise OSError if the link is gone."""

    def read(self) -> bytes:
        """Return the bytes available now (maybe none), without blocking."""

    def close(self) -> None:
        """Release the port."""


class EmulatedDevice(Protocol):
    """An in-process device (fes_stimulator.device_emulator): packets in, replies out."""

    def receive(self, data: bytes, now_s: float) -> bytes:
        """Execute the host's bytes at ``now_s``; return the immediate replies."""

    def poll(self, now_s: float) -> bytes:
        """Return what the device sends on its own by ``now_s``."""


class SerialTransport:
    """
    A pyserial port with the serial settings of the protocol (docs/protocols.md).

    pyserial configures the port (baud rate, parity, stop bits, flow control); writes go
    straight to its non-blocking file descriptor, so a write never waits (a blocking write with
    RTS/CTS held off would stall the device I/O loop, Stop included; pyserial's write timeout
    also trips when a loaded kernel is slow to report room). Bytes the driver cannot take at
    once wait in a backlog, flushed at every write and read; a backlog older than ``STALL_S``
    means the device stopped reading, and is reported as a lost port.
    """

    READ_SIZE = 4096
    STALL_S = 1.0

    SETTINGS = {
        # 115200 baud, 8N2, RTS/CTS
        SCIENCEMODE1: {'baudrate': 115200, 'parity': 'N', 'stopbits': 2, 'rtscts': True},
        # 460800 baud, 8E1, no flow control
        SCIENCEMODE2: {'baudrate': 460800, 'parity': 'E', 'stopbits': 1, 'rtscts': False},
    }

    def __init__(self, port: str, protocol: str) -> None:
        import serial  # pyserial: imported here so the pure modules do not need it
        settings = dict(self.SETTINGS[protocol])
        if os.path.realpath(port).startswith('/dev/pts/'):
            # A pseudo-terminal (the emulator) has no parity: Linux drops PARENB, and then
            # refuses it with EINVAL when the port is opened a second time.
            settings['parity'] = 'N'
        self._serial = serial.Serial(port, bytesize=8, timeout=0, exclusive=True, **settings)
        self._backlog = bytearray()
        self._backlog_since = 0.0

    def fileno(self) -> int:
        """Return the port's file descriptor (readable when the device sent something)."""
        return self._serial.fd

    def write(self, data: bytes) -> None:
        """Hand the bytes to the driver now (or queue them); raise OSError if the port is gone."""
        if not self._backlog:
            self._backlog_since = time.monotonic()
        self._backlog += data
        self._flush()

    def _flush(self) -> None:
        while self._backlog:
            try:
                written = os.write(self._serial.fd, self._backlog)
            except BlockingIOError:
                written = 0
            if written == 0:
                if time.monotonic() - self._backlog_since > self.STALL_S:
                    raise OSError(f'serial output stalled for {self.STALL_S} s')
                return
            del self._backlog[:written]
            self._backlog_since = time.monotonic()

    def read(self) -> bytes:
        """
        Return the bytes waiting in the input buffer (after flushing the output backlog).

        ``read`` (select, then os.read) rather than ``in_waiting`` (an ioctl), because a hung-up
        port (unplugged adapter, closed pty) shows only as an error of os.read.
        """
        self._flush()
        return self._serial.read(self.READ_SIZE)

    def close(self) -> None:
        """Close the port, ignoring errors of an already vanished one."""
        try:
            self._serial.close()
        except OSError:
            pass


def open_serial(port: str, protocol: str) -> Callable[[], SerialTransport]:
    """Return an opener of the serial port for ``StimulatorLink``."""
    def opener() -> SerialTransport:
        return SerialTransport(port, protocol)
    return opener


class LoopbackTransport:
    """
    An in-process byte pipe to an emulated device, with a settable time and a record of the wire.

    Bytes written by the host go straight into the device at the transport's current time
    ``t_s``; the device's replies (and what its ``poll`` produces) come back on the next
    ``read``. ``wire`` keeps every host byte, so a test can decode what went on the wire
    independently.
    """

    def __init__(self, device: EmulatedDevice, record: bool = True) -> None:
        self.device = device
        self.t_s = 0.0
        self.wire = bytearray()
        self.record = record
        self.broken: Optional[OSError] = None
        self._inbox = bytearray()

    def write(self, data: bytes) -> None:
        """Deliver the host's bytes to the device now."""
        if self.broken is not None:
            raise self.broken
        if self.record:
            self.wire += data
        self._inbox += self.device.receive(data, self.t_s)

    def read(self) -> bytes:
        """Return the device's replies and whatever it sends on its own by now."""
        if self.broken is not None:
            raise self.broken
        self._inbox += self.device.poll(self.t_s)
        data, self._inbox = bytes(self._inbox), bytearray()
        return data

    def inject(self, data: bytes) -> None:
        """Put bytes from the device side (unsolicited packets, garbage) on the line."""
        self._inbox += data

    def close(self) -> None:
        """Nothing to release."""
