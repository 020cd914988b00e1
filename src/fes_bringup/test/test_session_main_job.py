"""
The main job end to end: every node of the graph as a process, a whole session, its recording.

``./fes session`` with a short stand: the plant in lockstep, the emulated stimulator on a pty, the
real stimulator driver, the sensor nodes, supervisor, controller and recorder. The session must go
through every phase in order, never deliver above the configured limits, and its recording,
replayed through the recorded controller and parameters, must reproduce the recorded commands.
"""

import argparse
import math
import pathlib

from fes_bringup import graph, session, session_report
from fes_recording.replay import open_loop
from fes_recording.replay.cli import DEFAULT_FACTORY, run_replay
import pytest
import yaml

EXPECTED_PHASES = ['SITTING', 'STANDING_UP', 'STANDING', 'BUCKLE1', 'BUCKLE2', 'SIT_DOWN',
                   'SITTING']


def stimulator_limits() -> list:
    config = yaml.safe_load(graph.stimulator_channels_file().read_text())
    return config['stimulator']['ros__parameters']['max_pulse_width_us']


@pytest.mark.graph
@pytest.mark.slow
def test_a_whole_session_of_the_graph(ros_domain_id: int, tmp_path: pathlib.Path) -> None:
    args = session.parse_args(['--stand-s', '2', '--name', 'main_job_test',
                               '--bags-dir', str(tmp_path), '--wall-timeout-s', '120'])
    assert isinstance(args, argparse.Namespace)
    bag = session.run(args)
    report = session_report.analyse(str(bag))

    assert [name for _, name, _ in report.phases] == EXPECTED_PHASES, report.phases
    standing = report.phase_start('STANDING')
    buckle = report.phase_start('BUCKLE1')
    assert buckle - standing == pytest.approx(2.0, abs=0.05)   # the operator's stand, sim time
    for side in session_report.SIDES:
        end_velocity = report.knee_end_velocity_deg_s[side]
        assert end_velocity is not None and math.isfinite(end_velocity) and end_velocity > 0.0
    # What the stimulator delivered never exceeded the patient's limits, and it did stimulate.
    peaks = report.delivered_pulse_width_us.max(axis=0)
    limits = stimulator_limits()
    assert all(peak <= limit for peak, limit in zip(peaks, limits)), (peaks, limits)
    assert peaks[0] > 0.0 and peaks[4] > 0.0
    # Ends seated with the stimulation off.
    assert report.delivered_pulse_width_us[-1].max() == 0.0
    assert math.degrees(report.knee_rad['left'][-1]) > 70.0

    # Replayed through the recorded controller and parameters: the same commands.
    outcome = run_replay(str(bag))
    assert outcome.factory == DEFAULT_FACTORY
    assert outcome.comparison.matched > 500
    assert outcome.comparison.identical, open_loop.format_comparison(outcome.comparison)
