"""
A short soak of the whole real-time graph under every injected fault (about a minute).

One run (module fixture) of ``fes_bringup.soak.run_soak`` with each fault kind once, then the
checks of its report. Timing margins are not asserted: ``--tolerant-timing`` keeps a loaded test
machine from drowning the injected faults in spurious ones; the safety rules are the same.
"""

from fes_bringup.soak import run_soak
from fes_bringup.soak.schedule import FAULT_KINDS
from fes_control.controllers.phases import STANDING_UP
import pytest

pytestmark = pytest.mark.graph   # the soak leases a ROS domain and starts the graph itself

# Five faults 9 s apart from 6 s: each kind once, the e-stop last (schedule.py); the soak goes
# on past the duration until the last one is injected and recovered from.
ARGS = ['--duration', '43', '--first-fault-s', '6', '--fault-every-s', '9',
        '--recover-timeout-s', '20', '--sit-s', '1', '--stand-s', '3', '--tolerant-timing']
RELIABLE_PREFIX = 'stim/command'   # COMMAND_QOS is reliable: nothing may be lost
BEST_EFFORT_SHARE = 0.99           # SENSOR_QOS is best effort: DDS may drop a few under load


@pytest.fixture(scope='module')
def report() -> run_soak.SoakReport:
    # The soak leases a ROS domain of its own (fes_common.domains), as ./fes session does.
    result = run_soak.run(run_soak.parse_args(ARGS))
    print(result.text())
    return result


def test_no_safety_rule_broke_while_stimulation_flowed(report: run_soak.SoakReport) -> None:
    assert report.violations == [], report.text()
    assert report.deliveries > 100 and report.peak_pulse_width_us > 0.0
    assert STANDING_UP in report.phases_seen


def test_every_fault_kind_was_injected(report: run_soak.SoakReport) -> None:
    assert sorted(f.kind for f in report.faults) == sorted(FAULT_KINDS)


def test_the_graph_survived_every_fault_the_emergency_stop_included(
        report: run_soak.SoakReport) -> None:
    assert all(f.survived for f in report.faults), report.text()


def test_no_node_memory_grows_without_bound(report: run_soak.SoakReport) -> None:
    assert report.memory and report.growing == []


def test_the_recording_lost_nothing_outside_the_injected_faults(
        report: run_soak.SoakReport) -> None:
    assert report.gaps == [], report.text()
    assert report.published
    for key, published in report.published.items():
        if key.startswith(RELIABLE_PREFIX):
            assert report.recorded[key] == published, key
        else:   # outside the injected windows, as the gaps are judged
            assert report.recorded_share(key) >= BEST_EFFORT_SHARE, (key, report.text())
