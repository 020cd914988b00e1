"""The closed-loop latency benchmark, run briefly: it pairs commands with samples (no timing)."""

import math

from fes_bringup.timing import bench_loop
import pytest

pytestmark = pytest.mark.graph   # starts node processes on a ROS domain it leases itself


def test_the_benchmark_pairs_most_samples_of_both_chains_and_reads_cpu_shares() -> None:
    results = bench_loop.run([100.0], 2.0)
    assert [(r.chain, r.rate_hz) for r in results] == [('project', 100.0), ('baseline', 100.0)]
    project, baseline = results
    for result in results:
        # A wrong pairing (or a controller computing something else) answers almost nothing.
        assert result.latency.samples == 200
        assert result.latency.answered > result.latency.samples // 2
        assert math.isfinite(result.latency.p99_s) and result.latency.p50_s > 0.0
    assert set(project.cpu_percent) == {'goniometer', 'controller', 'stimulator'}
    assert set(baseline.cpu_percent) == {'baseline_in', 'baseline_mid', 'baseline_out'}
    assert all(share > 0.0 for share in project.cpu_percent.values())
    report = bench_loop.report(results, 2.0)
    assert 'project / baseline' in report and 'machine:' in report
