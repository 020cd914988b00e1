"""
Raw acquisition counts from the plant's truth: noise and quantisation per docs/contracts.md.

Each board's encoding is the inverse of the contract's default calibration
``value = sign * (gain * counts + offset)`` with sign +1, rounded and clipped to the ADC range.
Noise (Gaussian, per channel) is added before quantisation; the standard deviations are chosen
to be of the order of the sensors' resolution (goniometer and gyro) or of a force cell's noise.
"""

from dataclasses import dataclass
import math
from typing import Dict, Optional, Tuple

from fes_common.contract import GYRO_SEGMENTS, JOINT_NAMES, SENSOR_BOARDS
from fes_plant_sim.plant import Plant
import numpy as np


@dataclass(frozen=True)
class Board:
    """One acquisition board: rate, ADC range and the default calibration it inverts."""

    name: str
    rate_hz: float
    gain: float
    offset: float
    low: int
    high: int
    noise_sd: float     # in SI units of the channel


_GONIOMETER, _INSOLE, _GYRO, _HANDLE = SENSOR_BOARDS
BOARDS: Dict[str, Board] = {
    _GONIOMETER: Board(_GONIOMETER, 100.0, 2.0 * math.pi / 65535.0, -math.pi, 0, 65535,
                       math.radians(0.1)),
    _INSOLE: Board(_INSOLE, 100.0, 1000.0 / 4095.0, 0.0, 0, 4095, 3.0),
    _GYRO: Board(_GYRO, 200.0, (2000.0 / 32767.0) * math.pi / 180.0, 0.0, -32768, 32767,
                 math.radians(0.5)),
    _HANDLE: Board(_HANDLE, 100.0, 2000.0 / 4095.0, -1000.0, 0, 4095, 2.0),
}


def encode(board: Board, values_si: np.ndarray, rng: Optional[np.random.Generator]) -> np.ndarray:
    """Return the counts of ``values_si`` (noise added if ``rng`` is given), clipped to range."""
    values = np.asarray(values_si, float)
    if rng is not None and board.noise_sd > 0.0:
        values = values + rng.normal(0.0, board.noise_sd, values.shape)
    counts = np.rint((values - board.offset) / board.gain)
    # maximum/minimum rather than np.clip: the same values, without clip's Python-level wrapper
    # (this runs for every frame the plant publishes).
    return np.minimum(np.maximum(counts, board.low), board.high).astype(np.int32)


def decode(board: Board, counts: np.ndarray) -> np.ndarray:
    """Return SI values from counts with the contract's default calibration (sign +1)."""
    return board.gain * np.asarray(counts, float) + board.offset


def true_values(board: str, plant: Plant) -> np.ndarray:
    """Return the board's channels (SI, contract order) from the plant's present truth."""
    if board == _GONIOMETER:
        angles, _ = plant.joint_states()
        return np.array([angles[name] for name in JOINT_NAMES])
    if board == _INSOLE:
        return plant.insole_forces()
    if board == _HANDLE:
        return np.asarray(plant.handle_forces(), float)
    if board == _GYRO:
        rates = plant.segment_rates()
        values = []
        for segment in GYRO_SEGMENTS:
            # Sagittal rotation is about the lateral (y) axis of each segment.
            values += [0.0, rates[segment], 0.0]
        return np.array(values)
    raise KeyError(f'unknown board {board!r}; known: {sorted(BOARDS)}')


def sample_offsets(board: str, period_s: float) -> Tuple[float, ...]:
    """Return the sampling instants of ``board`` within one control period (from its start)."""
    rate = BOARDS[board].rate_hz
    count = max(1, int(round(period_s * rate)))
    return tuple(i / rate for i in range(count))
