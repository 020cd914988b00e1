"""The latency benchmark's pure parts: pairing, figures, /proc parsing, the sample pattern."""

import math
import os

from fes_bringup.timing import baseline_nodes, pattern
from fes_bringup.timing.proc_stats import cpu_seconds, parse_cpu_ticks, parse_rss_kib, rss_bytes
from fes_bringup.timing.sample_matching import SampleMatcher, summarise
import pytest


def test_packets_pair_with_the_latest_matching_sample_and_skipped_ones_are_lost() -> None:
    matcher = SampleMatcher(tolerance=0.5)
    for k, value in enumerate((10.0, 20.0, 30.0, 40.0, 50.0)):
        matcher.add_sample(0.01 * k, (value,))
    assert matcher.add_packet(0.004, (10.2,)) == 0          # 4 ms after sample 0
    assert matcher.add_packet(0.035, (40.0,)) == 3          # samples 1 and 2 never answered
    assert matcher.add_packet(0.036, (20.0,)) is None       # older than the last answered
    assert matcher.add_packet(0.037, (50.0,)) is None       # sample 4 not written yet
    assert matcher.unmatched_packets == 2
    figures = matcher.figures(0, 4)
    assert (figures.samples, figures.answered, figures.lost) == (4, 2, 2)
    # Sample 3 (written at 30 ms) answered at 35 ms: before sample 4 (40 ms), no miss.
    assert figures.deadline_misses == 0
    assert figures.max_s == pytest.approx(0.005)


def test_an_answer_after_the_next_sample_is_a_deadline_miss() -> None:
    matcher = SampleMatcher()
    matcher.add_sample(0.00, (1.0, 2.0))
    matcher.add_sample(0.01, (3.0, 4.0))
    matcher.add_sample(0.02, (5.0, 6.0))
    assert matcher.add_packet(0.012, (1.0, 2.0)) == 0       # after sample 1: a miss
    assert matcher.add_packet(0.013, (3.0, 9.0)) is None    # one channel wrong: no match
    assert matcher.add_packet(0.019, (3.0, 4.0)) == 1       # before sample 2: on time
    figures = matcher.figures(0, 2)
    assert figures.deadline_misses == 1
    assert figures.p50_s == pytest.approx((0.012 + 0.009) / 2)


def test_summary_of_nothing_is_nan_with_every_sample_lost() -> None:
    figures = summarise([], 7, 0)
    assert figures.lost == 7 and math.isnan(figures.p99_s)


def test_proc_stat_parsing_handles_spaces_and_parentheses_in_the_name() -> None:
    # proc(5): pid (comm) state ppid ... utime (14) stime (15) ...
    fields = ['S'] + [str(i) for i in range(4, 14)] + ['1234', '566'] + ['0'] * 30
    line = '42 (odd ) name) ' + ' '.join(fields)
    assert parse_cpu_ticks(line) == 1234 + 566
    assert parse_rss_kib('Name:\tx\nVmRSS:\t  2048 kB\n') == 2048
    assert parse_rss_kib('Name:\tkernel thread\n') is None


def test_this_process_has_cpu_time_and_memory_and_a_dead_pid_has_none() -> None:
    assert cpu_seconds(os.getpid()) > 0.0
    assert rss_bytes(os.getpid()) > 1024 * 1024
    assert cpu_seconds(2 ** 22 + 1) is None and rss_bytes(2 ** 22 + 1) is None


def test_the_pattern_gives_distinct_pulse_widths_by_the_pid_formula() -> None:
    params = pattern.controller_parameters()
    cycle = pattern.TEETH ** 2
    widths = pattern.expected_pulse_widths(cycle, params)
    # PID with ki = kd = 0: base + kp (knee - set point), config/controllers/controllers.yaml.
    base, setpoint = 250.0, 5.0
    for k in (0, 1, 31, 32, 33, 1000):
        left, right = pattern.knee_deg(k)
        assert widths[k][0] == pytest.approx(base + 4.0 * (left - setpoint), abs=0.05)
        assert widths[k][1] == pytest.approx(base + 4.0 * (right - setpoint), abs=0.05)
    assert len({(round(a), round(b)) for a, b in widths}) == cycle
    # Neighbouring teeth are further apart than the matching tolerance, both sides.
    lefts = sorted({round(a) for a, _ in widths})
    assert min(b - a for a, b in zip(lefts, lefts[1:])) > 2 * pattern.MATCH_TOLERANCE_US
    assert 150.0 <= min(min(w) for w in widths) and max(max(w) for w in widths) <= 320.0


def test_counts_round_trip_the_contract_calibration() -> None:
    angles = [0.0, math.radians(-15.0), 0.5, -0.5, math.radians(16.0), 1.0]
    decoded = pattern.angles_from(pattern.counts_for(angles))
    assert decoded == pytest.approx(angles, abs=2 * math.pi / 65535)
    assert pattern.counts_for([-math.pi, math.pi]) == [0, 65535]


def test_baseline_packet_carries_the_sequence_in_a_fixed_size() -> None:
    packet = baseline_nodes.encode_packet(123456)
    assert len(packet) == baseline_nodes.PACKET_BYTES
    assert baseline_nodes.decode_packet(packet) == 123456
