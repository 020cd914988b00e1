"""Signal health flags and counters, sequence tracking and latency statistics."""

import math

from fes_sensors.health import (FLAG_CORRUPTED, FLAG_DISCONNECTED, FLAG_NAN, FLAG_OUT_OF_RANGE,
                                FLAG_STALE, HealthMonitor, SequenceTracker)
from fes_sensors.latency_window import LatencyStats
import pytest


def monitor() -> HealthMonitor:
    return HealthMonitor(['a', 'b'], [-1.0, 0.0], [1.0, 10.0], stale_timeout_s=0.1,
                         corruption_window_s=1.0)


def flags(health: HealthMonitor, now_s: float) -> list:
    return [s.flags for s in health.status(now_s)]


def test_flag_values_are_those_of_signal_health_msg() -> None:
    from fes_msgs.msg import SignalHealth
    assert (FLAG_STALE, FLAG_NAN, FLAG_OUT_OF_RANGE, FLAG_CORRUPTED, FLAG_DISCONNECTED) == (
        SignalHealth.FLAG_STALE, SignalHealth.FLAG_NAN, SignalHealth.FLAG_OUT_OF_RANGE,
        SignalHealth.FLAG_CORRUPTED, SignalHealth.FLAG_DISCONNECTED)


def test_stale_before_any_sample_and_after_the_timeout() -> None:
    health = monitor()
    assert flags(health, 0.0) == [FLAG_STALE, FLAG_STALE]
    health.record_frame([0.5, 5.0], 1.0)
    assert flags(health, 1.099) == [0, 0]
    assert flags(health, 1.101) == [FLAG_STALE, FLAG_STALE]
    status = health.status(1.5)[0]
    assert status.age_s == pytest.approx(0.5) and status.last_value == 0.5


def test_nan_and_out_of_range_flag_only_their_signal_and_clear_on_a_good_sample() -> None:
    health = monitor()
    health.record_frame([math.nan, 5.0], 0.0)
    assert flags(health, 0.0) == [FLAG_NAN, 0]
    health.record_frame([0.2, 10.5], 0.01)
    assert flags(health, 0.01) == [0, FLAG_OUT_OF_RANGE]
    health.record_frame([0.3, 9.0], 0.02)
    assert flags(health, 0.02) == [0, 0]
    assert (health.nonfinite_samples, health.out_of_range_samples) == (1, 1)
    # age_s and last_value are those of the last valid sample.
    health.record_frame([math.inf, 11.0], 0.05)
    statuses = health.status(0.05)
    assert [s.last_value for s in statuses] == [0.3, 9.0]
    assert statuses[0].age_s == pytest.approx(0.03)


def test_impossible_counts_are_out_of_range_even_inside_the_si_range() -> None:
    health = monitor()
    health.record_frame([0.0, 5.0], 0.0, impossible=[False, True])
    assert flags(health, 0.0) == [0, FLAG_OUT_OF_RANGE]


def test_corruption_flag_lasts_for_the_window() -> None:
    health = monitor()
    health.record_frame([0.0, 5.0], 0.0)
    health.record_corruption(0.05, corrupted=1)
    health.record_frame([0.0, 5.0], 0.06)
    assert flags(health, 0.06) == [FLAG_CORRUPTED] * 2
    health.record_frame([0.0, 5.0], 1.05)
    assert flags(health, 1.05) == [FLAG_CORRUPTED] * 2
    health.record_frame([0.0, 5.0], 1.06)
    assert flags(health, 1.06) == [0, 0]
    health.record_corruption(1.07, dropped=3)
    assert (health.frames_corrupted, health.frames_dropped) == (1, 3)


def test_disconnect_flags_every_signal_and_counts_once() -> None:
    health = monitor()
    health.record_frame([0.0, 5.0], 0.0)
    health.set_connected(False)
    health.set_connected(False)
    assert flags(health, 0.01) == [FLAG_DISCONNECTED] * 2
    health.set_connected(True)
    assert flags(health, 0.01) == [0, 0]
    assert health.disconnects == 1


def test_bad_ranges_are_refused() -> None:
    with pytest.raises(ValueError, match="'b'"):
        HealthMonitor(['a', 'b'], [0.0, 2.0], [1.0, 2.0], 0.1, 1.0)


def test_sequence_tracker_counts_gaps_across_the_wrap() -> None:
    tracker = SequenceTracker()
    assert [tracker.update(s) for s in (2 ** 32 - 2, 2 ** 32 - 1, 0, 3)] == [1, 1, 1, 3]
    assert tracker.dropped == 2
    assert tracker.update(1) == 1            # backwards: a restart, not 2^32 - 3 drops
    assert (tracker.dropped, tracker.restarts) == (2, 1)


def test_latency_percentiles() -> None:
    stats = LatencyStats(window=100)
    for k in range(1, 101):
        stats.record(k * 1e-3)
    summary = stats.summary()
    # numpy's linear interpolation: p50 of 1..100 ms is 50.5 ms, p99 is 99.01 ms.
    assert summary['p50_s'] == pytest.approx(50.5e-3)
    assert summary['p99_s'] == pytest.approx(99.01e-3)
    assert summary['max_s'] == pytest.approx(0.1)
    assert math.isnan(LatencyStats().summary()['p50_s'])
