"""SerialTransport on a real pseudo-terminal: non-blocking writes, backlog, vanished port."""

import os
import tty

from fes_common.testing import wait_for
from fes_stimulator import sciencemode2 as sm2
from fes_stimulator.transport import SerialTransport
import pytest


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(master)
    os.set_blocking(master, False)
    yield master, os.ttyname(slave)
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


@pytest.mark.parametrize('protocol', ['sciencemode1', 'sciencemode2'])
def test_bytes_cross_the_pty_both_ways(pty_pair, protocol: str) -> None:
    master, path = pty_pair
    transport = SerialTransport(path, protocol)
    try:
        packet = sm2.encode_watchdog(4)
        transport.write(packet)
        received = bytearray()
        assert wait_for(lambda: received.extend(_read(master)) or bytes(received) == packet, 5.0)
        os.write(master, b'\x81\x41')
        answer = bytearray()
        assert wait_for(lambda: answer.extend(transport.read()) or bytes(answer) == b'\x81\x41',
                        5.0)
    finally:
        transport.close()


def test_unread_output_never_blocks_and_a_stall_is_an_error(pty_pair) -> None:
    master, path = pty_pair
    transport = SerialTransport(path, 'sciencemode2')
    transport.STALL_S = 0.2
    try:
        chunk = bytes(4096)
        for _ in range(64):               # far more than the pty buffers: never blocks
            transport.write(chunk)
        assert transport._backlog          # the rest waits in the backlog

        def stalled() -> bool:
            try:
                transport.read()
            except OSError:
                return True
            return False
        assert wait_for(stalled, 5.0)      # the device never reads: reported as lost
    finally:
        transport.close()


def test_backlog_drains_when_the_device_reads(pty_pair) -> None:
    master, path = pty_pair
    transport = SerialTransport(path, 'sciencemode2')
    try:
        data = bytes(range(256)) * 1024     # 256 KiB
        transport.write(data)
        received = bytearray()

        def drained() -> bool:
            received.extend(_read(master))
            transport.read()
            return len(received) == len(data)
        assert wait_for(drained, 20.0)
        assert bytes(received) == data
    finally:
        transport.close()


def test_closed_master_is_a_lost_port(pty_pair) -> None:
    master, path = pty_pair
    transport = SerialTransport(path, 'sciencemode2')
    try:
        os.close(master)
        with pytest.raises(OSError):
            for _ in range(3):
                transport.read()
    finally:
        transport.close()


def _read(fd: int) -> bytes:
    try:
        return os.read(fd, 65536)
    except BlockingIOError:
        return b''


@pytest.mark.parametrize('protocol', ['sciencemode1', 'sciencemode2'])
def test_a_pty_can_be_reopened(pty_pair, protocol: str) -> None:
    """Reconnection reopens the same port: the second open must work too."""
    master, path = pty_pair
    for _ in range(3):
        SerialTransport(path, protocol).close()
