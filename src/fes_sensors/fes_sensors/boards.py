"""The four acquisition boards: rate, channels, count range and default calibration."""

from dataclasses import dataclass
import math
from typing import Dict, Tuple


@dataclass(frozen=True)
class BoardSpec:
    """
    What one acquisition board gives (docs/contracts.md, raw acquisition frames table).

    Counts travel as 16-bit little-endian words: unsigned on the goniometer, insole and handle
    boards, two's complement on the gyroscope board (its counts are signed).
    """

    name: str
    board_id: int          # the board id byte of the serial frame
    rate_hz: float         # sampling rate of the board
    channels: int          # channel values per frame
    count_min: int         # smallest count the ADC can produce
    count_max: int         # largest count the ADC can produce
    signed: bool           # counts are two's complement on the wire
    gain: float            # default calibration gain, SI unit per count
    offset: float          # default calibration offset, SI unit


# docs/contracts.md: goniometer 16-bit over -pi..+pi rad at 100 Hz (paper 002: 16-bit quantisation,
# 100 Hz); insole 12-bit over 0..1000 N; gyroscope 16-bit signed over +-2000 deg/s at 200 Hz
# (paper 002: sensors recorded at 200 Hz); handle 12-bit over -1000..+1000 N.
BOARDS: Dict[str, BoardSpec] = {
    'goniometer': BoardSpec('goniometer', 1, 100.0, 6, 0, 65535, False,
                            2.0 * math.pi / 65535.0, -math.pi),
    'insole': BoardSpec('insole', 2, 100.0, 6, 0, 4095, False, 1000.0 / 4095.0, 0.0),
    'gyro': BoardSpec('gyro', 3, 200.0, 21, -32768, 32767, True,
                      (2000.0 / 32767.0) * math.pi / 180.0, 0.0),
    'handle': BoardSpec('handle', 4, 100.0, 6, 0, 4095, False, 2000.0 / 4095.0, -1000.0),
}

BOARDS_BY_ID: Dict[int, BoardSpec] = {spec.board_id: spec for spec in BOARDS.values()}

BOARD_NAMES: Tuple[str, ...] = tuple(BOARDS)


def board(name: str) -> BoardSpec:
    """Return the spec of the named board, or raise ValueError naming the known boards."""
    try:
        return BOARDS[name]
    except KeyError:
        raise ValueError(f"unknown board '{name}' (known: {', '.join(BOARD_NAMES)})") from None
