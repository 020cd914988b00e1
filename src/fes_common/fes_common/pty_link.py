"""
A pseudo-terminal in raw mode whose slave side is reached through a symlink, like a device path.

What the emulated devices (stimulator, acquisition boards) and the timing benchmark open, so
that a node under test opens ``link`` exactly as it would open /dev/ttyUSB0. Plain Python.
"""

import os
import tty
from typing import Optional


class PtyLink:
    """A raw pty pair; ``link`` is a symlink to the slave, made and replaced atomically."""

    def __init__(self, link: str) -> None:
        self.link = link
        master, slave = os.openpty()
        # Raw mode on both sides: no echo, no line editing, no newline translation of the
        # binary frames, whichever side a reader or writer takes.
        tty.setraw(slave)
        tty.setraw(master)
        # A master nobody reads must never block its writer (the plant, the emulator).
        os.set_blocking(master, False)
        self.master: Optional[int] = master
        self.slave: Optional[int] = slave
        self.slave_path = os.ttyname(slave)
        temporary = f'{link}.{os.getpid()}.tmp'
        if os.path.lexists(temporary):
            os.unlink(temporary)
        os.symlink(self.slave_path, temporary)
        os.replace(temporary, link)   # a reader never sees a half-made link

    def close(self) -> None:
        """Remove the link and close both sides (a reader of the slave gets an I/O error)."""
        if os.path.islink(self.link) and os.readlink(self.link) == self.slave_path:
            os.unlink(self.link)
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None
