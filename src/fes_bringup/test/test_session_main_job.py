"""
The main job end to end: every node of the graph as a process, a whole session, its recording.

``./fes session``: the plant in lockstep, the emulated stimulator on a pty, the real stimulator
driver, the sensor nodes, supervisor, controller and recorder, on the ROS_DOMAIN_ID the user set.
After 2 s of standing the session is sent SIGTERM (a service manager's stop, which counts as a
Ctrl-C; the next test presses Ctrl-C itself): the session must sit the patient down, go
through every phase in order, never deliver above the configured limits, print its summary,
and its recording, replayed through the recorded controller and parameters, must reproduce the
recorded commands. Every node published a diagnostic status, and every status it recorded has
a group in the aggregator's configuration.
"""

import math
import os
import pathlib
import signal

from fes_bringup import graph, session, session_report
from fes_common.config import config_path
from fes_msgs.msg import Phase
from fes_plant_sim.batch import CONTROL_PERIOD_S
from fes_recording import bag_reader
from fes_recording.replay import open_loop
from fes_recording.replay.cli import DEFAULT_FACTORY, run_replay
import pytest
import yaml

# The stand the SIGTERM interrupts, s of simulated time.
STAND_BEFORE_CTRL_C_S = 2.0

EXPECTED_PHASES = ['SITTING', 'STANDING_UP', 'STANDING', 'BUCKLE1', 'BUCKLE2', 'SIT_DOWN',
                   'SITTING']


def stimulator_limits() -> list:
    config = yaml.safe_load(graph.stimulator_channels_file().read_text())
    return config['stimulator']['ros__parameters']['max_pulse_width_us']


def aggregator_groups() -> list:
    config = yaml.safe_load(config_path('fes_bringup', 'bringup',
                                        'diagnostic_aggregator.yaml').read_text())
    analyzers = config['analyzers']['ros__parameters']
    return [group['contains'] for group in analyzers.values() if isinstance(group, dict)]


class StopWhileStanding:
    """Sends the session SIGTERM once, after the patient has stood for STAND_BEFORE_CTRL_C_S."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.standing_since = None
        self.pressed = False
        self.pressed_at_s = None
        on_clock = session.Operator._on_clock

        def watch(operator: session.Operator, msg: object) -> None:
            on_clock(operator, msg)
            if operator.phase == Phase.STANDING and self.standing_since is None:
                self.standing_since = operator.sim_time_s
            if (self.standing_since is not None and not self.pressed and
                    operator.sim_time_s >= self.standing_since + STAND_BEFORE_CTRL_C_S):
                self.pressed = True
                self.pressed_at_s = operator.sim_time_s
                os.kill(os.getpid(), signal.SIGTERM)

        monkeypatch.setattr(session.Operator, '_on_clock', watch)


@pytest.mark.graph
@pytest.mark.slow
def test_a_whole_session_of_the_graph(ros_domain_id: int, tmp_path: pathlib.Path,
                                      monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture) -> None:
    ctrl_c = StopWhileStanding(monkeypatch)
    reports = []   # the summary's own analysis of the recording, not done twice
    analyse = session_report.analyse
    monkeypatch.setattr(session_report, 'analyse',
                        lambda path: reports.append(analyse(path)) or reports[-1])
    # A stand far longer than the test: only the Ctrl-C can end it.
    status = session.main(['--stand-s', '600', '--name', 'main_job_test', '--bags-dir',
                           str(tmp_path), '--plots-dir', str(tmp_path / 'plots'),
                           '--wall-timeout-s', '120'])
    captured = capsys.readouterr()
    output = captured.out
    assert status == 0 and ctrl_c.pressed, output
    assert 'Traceback' not in captured.err + output, captured.err
    assert f'ROS domain {ros_domain_id}, your ROS_DOMAIN_ID' in output
    assert 'SIGTERM: sitting the patient down' in output
    assert 'Knee end velocity (entering SIT_DOWN)' in output   # the summary
    assert (tmp_path / 'plots' / 'knee_and_pulse_width.png').stat().st_size > 0
    bag = tmp_path / 'main_job_test.mcap'
    [report] = reports
    assert report.bag == str(bag)

    assert [name for _, name, _ in report.phases] == EXPECTED_PHASES, report.phases
    standing = report.phase_start('STANDING')
    buckle = report.phase_start('BUCKLE1')
    assert buckle - standing >= STAND_BEFORE_CTRL_C_S   # not before the Ctrl-C
    # The sit-down came with the Ctrl-C: the request is a service call in wall time, while the
    # lockstep graph runs up to about 10x faster than real time, so a 0.1 s wall delay is 1 s of
    # simulated time; a sit-down that did not come with the Ctrl-C would start after the 600 s.
    # The phase carries the stamp of the sample it was decided on, which may be the sample of the
    # period the operator's clock had just left (seen: BUCKLE1 at 9.85 for a press at 9.86).
    assert -CONTROL_PERIOD_S - 1e-9 <= buckle - ctrl_c.pressed_at_s < 2.0, (
        buckle, ctrl_c.pressed_at_s, output)
    for side in session_report.SIDES:
        # Measured on both sides (flexion positive). ONZOFF brakes the knee to near zero by the
        # seat angle and its zone may re-extend it a little (seen: -2.4 deg/s), so the sign is
        # the controller's, not the summary's; beyond 300 deg/s the measure would be wrong.
        end_velocity = report.knee_end_velocity_deg_s[side]
        assert end_velocity is not None and math.isfinite(end_velocity)
        assert abs(end_velocity) < 300.0, end_velocity
    # What the stimulator delivered never exceeded the patient's limits, and it did stimulate.
    peaks = report.delivered_pulse_width_us.max(axis=0)
    limits = stimulator_limits()
    assert all(peak <= limit for peak, limit in zip(peaks, limits)), (peaks, limits)
    assert peaks[0] > 0.0 and peaks[4] > 0.0
    # Ends seated with the stimulation off.
    assert report.delivered_pulse_width_us[-1].max() == 0.0
    assert math.degrees(report.knee_rad['left'][-1]) > 70.0

    # Every node's diagnostic status falls in a group of the aggregator's configuration.
    names = {status.name for _, _, msg in bag_reader.iter_decoded(str(bag), ['/diagnostics'])
             for status in msg.status}
    assert names, 'no /diagnostics recorded'
    groups = aggregator_groups()
    unmatched = [name for name in names
                 if not any(any(word in name for word in group) for group in groups)]
    assert not unmatched, unmatched
    # And every node of the graph published one.
    silent = [spec.executable for spec in graph.session_graph(graph.GraphOptions())
              if not any(spec.executable in name for name in names)]
    assert not silent, (silent, names)

    # Replayed through the recorded controller and parameters: the same commands.
    outcome = run_replay(str(bag))
    assert outcome.factory == DEFAULT_FACTORY
    assert outcome.comparison.matched > 500
    assert outcome.comparison.identical, open_loop.format_comparison(outcome.comparison)


@pytest.mark.graph
@pytest.mark.slow
def test_a_second_ctrl_c_stops_the_stimulation_at_once(ros_domain_id: int,
                                                       tmp_path: pathlib.Path,
                                                       monkeypatch: pytest.MonkeyPatch,
                                                       capsys: pytest.CaptureFixture) -> None:
    # Ctrl-C, then SIGTERM (either counts as a press), 0.5 s into the stand-up, while the
    # quadriceps are being ramped up.
    pressed_at = []
    on_clock = session.Operator._on_clock

    def watch(operator: session.Operator, msg: object) -> None:
        on_clock(operator, msg)
        if operator.phase == Phase.STANDING_UP and not pressed_at:
            pressed_at.append(operator.sim_time_s + 0.5)
        if pressed_at and len(pressed_at) < 3 and operator.sim_time_s >= pressed_at[0]:
            pressed_at.append(operator.sim_time_s)
            os.kill(os.getpid(), signal.SIGINT if len(pressed_at) == 2 else signal.SIGTERM)

    monkeypatch.setattr(session.Operator, '_on_clock', watch)
    status = session.main(['--stand-s', '600', '--name', 'stopped', '--bags-dir', str(tmp_path),
                           '--wall-timeout-s', '120'])
    output = capsys.readouterr()
    assert status == session.EXIT_STOPPED, output
    assert 'Ctrl-C: sitting the patient down' in output.out
    assert 'SIGTERM again: emergency stop' in output.out and 'stopped at once' in output.out
    assert 'Traceback' not in output.out + output.err
    assert 'stimulator state ESTOP, output zero' in output.out
    stop_s = pressed_at[-1]
    # What the emulated device delivered: stimulation up to the stop, none at the end of the
    # recording, which the session stops only once the stimulator reports the stop.
    bag = str(tmp_path / 'stopped.mcap')
    delivered = [(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                  max(msg.pulse_width_us))
                 for _, _, msg in bag_reader.iter_decoded(bag, ['/stim/delivered'])]
    assert any(width > 0.0 for t, width in delivered if t < stop_s)
    assert delivered[-1][1] == 0.0, delivered[-5:]
    after = [width for t, width in delivered if t > stop_s + 0.02]
    assert not after or max(after) == 0.0
