"""
An in-process transport between the host link and an emulated device (tests, fuzzing, benches).

Bytes written by the host go straight into the device at the transport's current time ``t_s``;
the device's replies (and what ``poll`` produces) come back on the next ``read``. ``wire`` keeps
every host byte, so a test can decode what went "on the wire" independently.
"""

from typing import Optional


class LoopbackTransport:
    """A byte pipe to a device emulator, with a settable time and a record of the host bytes."""

    def __init__(self, device: object, record: bool = True) -> None:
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
