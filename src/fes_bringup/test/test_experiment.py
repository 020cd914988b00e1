"""
Paper 002's experiment in simulation (fes_bringup.experiment) on the plant's batch API.

On the same simulated patient (002's subject 1, nominal conditions), the knee end velocity as
SIT_DOWN is entered is lower with ONZOFF than with On/Off, and lower with On/Off than open loop;
and the experiment's table is built from those same per-trial velocities.
"""

import math

from fes_bringup import experiment
from fes_bringup.sweeps import outcomes
from fes_control.controllers.factory import default_parameter_file
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, SIT_DOWN, STANDING
from fes_plant_sim import batch
from fes_plant_sim.patient import load_named
import numpy as np
import pytest

VALUES = experiment.read_parameter_files([default_parameter_file()])


def sit_down(strategy: str) -> batch.Trace:
    session = experiment.make_session(VALUES, strategy, stand_s=1.0)
    return batch.run_trial(load_named('p1_paper002_female'), session, 8.0,
                           stop_when_seated=True)


def test_same_patient_onzoff_below_onoff_below_open_loop() -> None:
    traces = {strategy: sit_down(strategy) for strategy in experiment.STRATEGIES}
    end = {s: outcomes.knee_end_velocity_deg_s(t) for s, t in traces.items()}
    assert all(math.isfinite(v) for v in end.values()), end
    assert end['onzoff'] < end['onoff'] < end['open_loop'], end
    for trace in traces.values():
        # Standing, sit-down requested after 1 s, the three sub-phases in order, seated.
        order = [p for i, p in enumerate(trace.phase) if i == 0 or p != trace.phase[i - 1]]
        assert order[:4] == [STANDING, BUCKLE1, BUCKLE2, SIT_DOWN], order
        assert trace.seated_at_s is not None
        index = trace.phase.index(SIT_DOWN)
        # Measured at the same knee angle for every controller: the shared seat angle, which
        # the supervisor waits for on both knees (each leg has its own).
        knees = np.minimum(trace.angles['knee_left'], trace.angles['knee_right'])
        assert math.degrees(knees[index]) >= 80.0
        assert math.degrees(knees[index - 1]) < 80.0


def test_knee_end_velocity_is_the_velocity_of_the_first_sit_down_period() -> None:
    trace = sit_down('onzoff')
    index = trace.phase.index(SIT_DOWN)
    expected = trace.velocities['knee_left'][index] * 180.0 / math.pi
    assert outcomes.knee_end_velocity_deg_s(trace) == pytest.approx(expected)


def test_report_has_mean_sd_and_rank_sum_of_the_trials() -> None:
    results = experiment.run(VALUES, trials=3, seed=5, strategies=('onoff', 'onzoff'),
                             progress=False)
    lines = experiment.report(results, 3, 5)
    onzoff = results['onzoff'].valid
    assert any(f'{onzoff.mean():.1f} +- {onzoff.std(ddof=1):.1f}' in line for line in lines)
    p = experiment.rank_sum_p(onzoff, results['onoff'].valid)
    assert any(f'p = {p:.2g}' in line for line in lines)
    assert any('67.6 +- 33.1' in line for line in lines)
    assert np.isfinite(results['onoff'].end_velocity_deg_s).sum() == results['onoff'].valid.size
