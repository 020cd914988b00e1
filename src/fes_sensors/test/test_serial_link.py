"""The serial reader on an emulated board's pseudo-terminal: frames, unplug, plug back."""

import os
import threading

from fes_common.testing import wait_for
from fes_sensors.boards import BOARDS
from fes_sensors.frame_codec import FrameParser
from fes_sensors.pty_board import PtyBoard
from fes_sensors.serial_link import Backoff, SerialReader
import pytest

SPEC = BOARDS['goniometer']


class Sink:
    """What the reader hands over: decoded frames and link events."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.parser = FrameParser()
        self.sequences: list = []
        self.links: list = []

    def on_data(self, data: bytes, received: float) -> None:
        with self.lock:
            self.sequences += [f.sequence for f in self.parser.feed(data)]

    def on_link(self, connected: bool, reason: str) -> None:
        with self.lock:
            self.links.append(connected)
            if connected:
                self.parser.reset()

    def snapshot(self) -> tuple:
        with self.lock:
            return list(self.sequences), list(self.links)


def test_backoff_doubles_up_to_the_maximum_and_resets() -> None:
    backoff = Backoff(0.1, 0.5)
    assert [backoff.next_delay() for _ in range(5)] == pytest.approx([0.1, 0.2, 0.4, 0.5, 0.5])
    backoff.reset()
    assert backoff.next_delay() == pytest.approx(0.1)
    with pytest.raises(ValueError):
        Backoff(1.0, 0.5)


def test_every_failed_open_is_reported_with_the_port_and_the_retry(tmp_path: os.PathLike) -> None:
    errors = []
    sink = Sink()
    port = str(tmp_path / 'no_such_board')
    reader = SerialReader(port, 460800, sink.on_data, sink.on_link, Backoff(0.02, 0.05),
                          on_open_error=errors.append)
    reader.start()
    try:
        assert wait_for(lambda: len(errors) >= 3, 5.0)
    finally:
        reader.stop()
    assert all(error.startswith(f'open {port}: ') and 'retrying in' in error
               for error in errors), errors
    assert sink.snapshot()[1] == []     # never reported as a link that opened


def test_unplugged_board_is_reopened_and_frames_flow_again(tmp_path: os.PathLike) -> None:
    link = str(tmp_path / 'gonio')
    board = PtyBoard(SPEC, link)
    sink = Sink()
    reader = SerialReader(link, 460800, sink.on_data, sink.on_link, Backoff(0.02, 0.1))
    board.plug()
    reader.start()
    try:
        assert wait_for(lambda: sink.snapshot()[1] == [True], 5.0)
        sequence = 0

        def send_until(predicate) -> bool:
            def step() -> bool:
                nonlocal sequence
                sequence += 1
                board.write(board.encode(sequence, [1000] * 6))
                return predicate()
            return wait_for(step, 5.0)

        assert send_until(lambda: len(sink.snapshot()[0]) >= 5)
        board.unplug()
        assert not os.path.lexists(link)
        assert wait_for(lambda: sink.snapshot()[1] == [True, False], 5.0)
        assert not board.write(board.encode(999, [1] * 6))     # nobody to send to
        board.plug()
        assert wait_for(lambda: sink.snapshot()[1] == [True, False, True], 5.0)
        before = len(sink.snapshot()[0])
        assert send_until(lambda: len(sink.snapshot()[0]) >= before + 5)
        sequences = sink.snapshot()[0]
        assert sequences == sorted(sequences) and 999 not in sequences
        assert reader.callback_errors == 0
    finally:
        reader.stop()
        board.unplug()


def test_emulator_clamps_counts_its_word_cannot_carry(tmp_path: os.PathLike) -> None:
    board = PtyBoard(SPEC, str(tmp_path / 'x'))
    parser = FrameParser()
    frames = parser.feed(board.encode(1, [-5, 70000, 1, 2, 3, 4]))
    assert list(frames[0].counts) == [0, 65535, 1, 2, 3, 4]
    assert board.frames_saturated == 1
