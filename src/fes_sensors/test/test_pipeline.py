"""At the calibration level: NaN and out-of-range values through a board's chain."""

import math

from fes_sensors.boards import BOARDS
from fes_sensors.calibration import Calibration
from fes_sensors.frame_codec import encode_frame
from fes_sensors.health import (FLAG_CORRUPTED, FLAG_NAN, FLAG_OUT_OF_RANGE, HealthMonitor)
from fes_sensors.pipeline import BoardPipeline
from fes_sensors.velocity_filter import design_lowpass, VelocityEstimator
import numpy as np
import pytest

SPEC = BOARDS['goniometer']
MID = 32768   # counts of 0 rad, within half a count: -pi + 32768 * 2 pi / 65535


def pipeline() -> BoardPipeline:
    calibration = Calibration([SPEC.gain] * 6, [SPEC.offset] * 6, [1.0] * 6)
    health = HealthMonitor([f's{k}' for k in range(6)], [-0.5] * 6, [2.5] * 6, 0.1, 1.0)
    return BoardPipeline(SPEC, calibration, health)


def flags(chain: BoardPipeline, now_s: float) -> list:
    return [s.flags for s in chain.health.status(now_s)]


def test_nan_sample_flags_its_signal_and_the_chain_recovers() -> None:
    chain = pipeline()
    estimator = VelocityEstimator(design_lowpass(7, 27.5, SPEC.rate_hz), SPEC.rate_hz)
    for k in range(5):
        sample = chain.process(k, [MID + 10 * k] * 6, k * 0.01)
        estimator.update(float(sample.values[1]))
    sample = chain.process(5, [MID, math.nan, MID, MID, MID, MID], 0.05)
    assert math.isnan(sample.values[1]) and np.isfinite(sample.values[[0, 2, 3, 4, 5]]).all()
    assert flags(chain, 0.05) == [0, FLAG_NAN, 0, 0, 0, 0]
    assert math.isnan(estimator.update(float(sample.values[1])))
    assert chain.health.nonfinite_samples == 1
    sample = chain.process(6, [MID] * 6, 0.06)
    assert flags(chain, 0.06) == [0] * 6
    assert math.isnan(estimator.update(float(sample.values[1])))       # restarting
    sample = chain.process(7, [MID + 10] * 6, 0.07)
    assert estimator.update(float(sample.values[1])) == pytest.approx(10 * SPEC.gain * 100)


def test_out_of_range_value_and_impossible_count() -> None:
    chain = pipeline()
    beyond = MID + int(3.0 / SPEC.gain)      # 3 rad: outside the 2.5 rad plausible range
    chain.process(0, [MID, beyond, MID, MID, MID, MID], 0.0)
    assert flags(chain, 0.0) == [0, FLAG_OUT_OF_RANGE, 0, 0, 0, 0]
    chain.process(1, [MID, MID, MID, MID, 70000, MID], 0.01)   # more than 16 bits can give
    assert flags(chain, 0.01) == [0, 0, 0, 0, FLAG_OUT_OF_RANGE, 0]
    assert chain.health.out_of_range_samples == 2
    assert chain.health.last_values()[1] == pytest.approx(-math.pi + MID * SPEC.gain)


def test_wrong_channel_count_and_sequence_gap_are_corruption() -> None:
    chain = pipeline()
    chain.process(0, [MID] * 6, 0.0)
    assert chain.process(1, [MID] * 5, 0.01) is None
    sample = chain.process(4, [MID] * 6, 0.02)
    assert sample.periods == 4
    assert (chain.health.frames_corrupted, chain.health.frames_dropped) == (1, 3)
    assert flags(chain, 0.02) == [FLAG_CORRUPTED] * 6


def test_serial_bytes_with_a_corrupted_frame_and_a_foreign_board() -> None:
    chain = pipeline()
    frames = [bytearray(encode_frame(SPEC.board_id, k, [MID + k] * 6)) for k in range(5)]
    frames[2][10] ^= 0xFF
    insole = encode_frame(BOARDS['insole'].board_id, 0, [1] * 6)
    samples = chain.feed_bytes(b''.join(bytes(f) for f in frames[:4]) + insole
                               + bytes(frames[4]), 0.0)
    assert [s.sequence for s in samples] == [0, 1, 3, 4]
    # One checksum failure, one frame of the wrong board; frame 2 also shows as a gap.
    assert (chain.health.frames_corrupted, chain.health.frames_dropped) == (2, 1)


def test_zero_refuses_an_unhealthy_or_seated_posture_and_accepts_standing() -> None:
    chain = pipeline()
    with pytest.raises(ValueError, match='no sample'):
        chain.zero(0.35, 0.0)
    seated = MID + int(1.5 / SPEC.gain)
    chain.process(0, [MID, seated, MID, MID, MID, MID], 0.0)
    with pytest.raises(ValueError, match='channel 1'):
        chain.zero(0.35, 0.0)
    chain.process(1, [MID, math.nan, MID, MID, MID, MID], 0.01)
    with pytest.raises(ValueError, match="'s1'"):
        chain.zero(0.35, 0.01)
    standing = MID + int(0.05 / SPEC.gain)
    chain.process(2, [standing] * 6, 0.02)
    with pytest.raises(ValueError, match='unhealthy'):
        chain.zero(0.35, 0.5)                       # nothing new for 0.48 s: stale
    reference = chain.zero(0.35, 0.02)
    np.testing.assert_allclose(reference, -math.pi + standing * SPEC.gain)
    sample = chain.process(3, [standing] * 6, 0.03)
    np.testing.assert_allclose(sample.values, 0.0, atol=1e-12)


def test_every_sample_of_one_read_keeps_its_own_values() -> None:
    # Several frames arrive in one read under load: each sample must carry its own frame's
    # values (the velocity filter is fed from them), not the last frame's.
    chain = pipeline()
    chain.process(0, [MID] * 6, 0.0)
    chain.zero(0.35, 0.0)
    chunk = b''.join(encode_frame(SPEC.board_id, k, [MID + 100 * k] * 6) for k in range(1, 5))
    samples = chain.feed_bytes(chunk, 0.01)
    expected = [-math.pi + (MID + 100 * k) * SPEC.gain for k in range(1, 5)]
    np.testing.assert_allclose([s.uncorrected[3] for s in samples], expected)
    np.testing.assert_allclose([s.values[3] for s in samples],
                               [e - expected[0] + 100 * SPEC.gain for e in expected])
