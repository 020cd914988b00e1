"""
One board's processing from raw counts to checked SI values, shared by the four sensor nodes.

Plain Python: the nodes feed it frames (from the plant's AcquisitionFrames or from the serial
parser) and publish what it returns.
"""

from dataclasses import dataclass
from typing import List, Optional, Sequence

from fes_sensors.boards import BoardSpec
from fes_sensors.calibration import Calibration, counts_in_range
from fes_sensors.frame_codec import FrameParser
from fes_sensors.health import FLAG_CORRUPTED, HealthMonitor, SequenceTracker
import numpy as np


@dataclass(frozen=True)
class Sample:
    """The calibrated values of one frame, and the sample periods since the previous frame."""

    sequence: int
    values: np.ndarray          # calibrated, zero reference subtracted
    uncorrected: np.ndarray     # calibrated, before the zero reference
    periods: int


class BoardPipeline:
    """Validate a frame's shape and sequence, calibrate it, and update the board's health."""

    def __init__(self, spec: BoardSpec, calibration: Calibration, health: HealthMonitor) -> None:
        if calibration.channels != spec.channels or len(health.names) != spec.channels:
            raise ValueError(f'the {spec.name} board has {spec.channels} channels: calibration '
                             f'has {calibration.channels}, health {len(health.names)}')
        self.spec = spec
        self.calibration = calibration
        self.health = health
        self.sequence = SequenceTracker()
        self.parser = FrameParser()
        self._parser_corrupted = 0
        self.last_uncorrected: Optional[np.ndarray] = None

    def process(self, sequence: int, counts: Sequence[float], now_s: float) -> Optional[Sample]:
        """
        Process one frame received at ``now_s``; return its sample, or None if it is malformed.

        A frame with the wrong number of channels counts as corrupted. Counts are floats so that
        a test (or a future board) can hand NaN through to the health check.
        """
        if len(counts) != self.spec.channels:
            self.health.record_corruption(now_s, corrupted=1)
            return None
        dropped_before = self.sequence.dropped
        periods = self.sequence.update(sequence)
        self.health.record_corruption(now_s, dropped=self.sequence.dropped - dropped_before)
        uncorrected = self.calibration.uncorrected(counts)
        values = uncorrected - self.calibration.zero
        impossible = ~counts_in_range(counts, self.spec.count_min, self.spec.count_max)
        self.health.record_frame(values, now_s, impossible)
        self.last_uncorrected = uncorrected
        return Sample(sequence, values, uncorrected, periods)

    def feed_bytes(self, data: bytes, now_s: float) -> List[Sample]:
        """Parse serial bytes; process the frames of this board they complete."""
        samples = []
        for frame in self.parser.feed(data):
            if frame.board_id != self.spec.board_id:
                # Another board's frames on this port: a wiring error, counted as corruption.
                self.health.record_corruption(now_s, corrupted=1)
                continue
            sample = self.process(frame.sequence, frame.counts, now_s)
            if sample is not None:
                samples.append(sample)
        new_corrupted = self.parser.frames_corrupted - self._parser_corrupted
        self._parser_corrupted = self.parser.frames_corrupted
        self.health.record_corruption(now_s, corrupted=new_corrupted)
        return samples

    def link_changed(self, connected: bool) -> None:
        """Record the serial link going up (fresh parser and sequence) or down."""
        self.health.set_connected(connected)
        if connected:
            self.parser.reset()
            self.sequence.reset()

    def zero(self, max_correction: Optional[float], now_s: float) -> np.ndarray:
        """
        Make the last frame's values the reference; raise ValueError if that is unsafe.

        Unsafe: no sample yet, or a signal that is stale, NaN, out of range or disconnected
        (a corrupted frame in the recent past does not matter: the last frame was valid).
        """
        if self.last_uncorrected is None:
            raise ValueError('no sample received yet')
        for status in self.health.status(now_s):
            if status.flags & ~FLAG_CORRUPTED:
                raise ValueError(f"signal '{status.name}' is unhealthy (flags {status.flags})")
        return self.calibration.set_zero(self.last_uncorrected, max_correction)
