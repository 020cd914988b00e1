"""
An acquisition board emulated on a pseudo-terminal: frames written to the master side.

Plain Python. The slave side's path is exposed as a symlink so a node opens it like a device;
"unplugging" closes both sides and removes the link, as a USB adapter vanishing would.
"""

import os
from typing import Optional, Sequence

from fes_common.pty_link import PtyLink
from fes_sensors.boards import BoardSpec
from fes_sensors.frame_codec import encode_frame


class PtyBoard:
    """Write one board's frames to a pseudo-terminal, with faults injected on demand."""

    def __init__(self, spec: BoardSpec, link: str) -> None:
        self.spec = spec
        self.link = link
        self._pty: Optional[PtyLink] = None
        self.slave_path = ''
        self.frames_written = 0
        self.frames_unsent = 0      # written while unplugged or with a full buffer
        self.frames_saturated = 0   # counts outside the 16-bit word, clamped
        self._low, self._high = (-32768, 32767) if spec.signed else (0, 65535)

    @property
    def plugged(self) -> bool:
        """Return True while the pseudo-terminal exists."""
        return self._pty is not None

    def plug(self) -> str:
        """Create the pseudo-terminal and the link to its slave; return the slave's path."""
        if self._pty is None:
            self._pty = PtyLink(self.link)
            self.slave_path = self._pty.slave_path
        return self.slave_path

    def unplug(self) -> None:
        """Remove the link and close the pseudo-terminal (readers get an I/O error)."""
        if self._pty is not None:
            self._pty.close()
            self._pty = None

    def encode(self, sequence: int, counts: Sequence[int]) -> bytes:
        """Encode counts as the board does, clamping those its 16-bit word cannot carry."""
        clamped = [min(self._high, max(self._low, int(c))) for c in counts]
        if clamped != [int(c) for c in counts]:
            self.frames_saturated += 1
        return encode_frame(self.spec.board_id, sequence, clamped)

    def write(self, data: bytes) -> bool:
        """Write bytes to the line; return False (and count) if unplugged or the buffer is full."""
        if self._pty is None:
            self.frames_unsent += 1
            return False
        try:
            written = os.write(self._pty.master, data)
        except BlockingIOError:
            written = 0
        if written < len(data):
            # A partial frame reaches the reader as line noise, like a real overrun.
            self.frames_unsent += 1
            return False
        self.frames_written += 1
        return True
