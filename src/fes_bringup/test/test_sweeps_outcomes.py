"""
The outcome measures of a sit-down trial, on a real batch trial and on edited copies of it.

Each measure is checked against an independent reading of the trace (the first period the
seat carries weight, the knee angles around it) and on traces edited so the answer is known.
"""

import dataclasses
import math

from fes_bringup.sweeps import outcomes, runner
from fes_bringup.sweeps.tune import SitDownSession
from fes_control.controllers.factory import default_parameter_file, read_parameter_files
from fes_control.controllers.phases import STANDING
from fes_plant_sim import batch
import numpy as np
import pytest

VALUES = read_parameter_files([default_parameter_file()])
SESSION = SitDownSession(tuple(sorted(VALUES.items())), 'onzoff', 1.0)


@pytest.fixture(scope='module')
def trace() -> batch.Trace:
    # Trial 1 of seed 2 ends seated after 3 s (checked below), in about 0.3 s of CPU.
    trial_set = runner.TrialSet(SESSION, outcomes.sit_down_outcomes, count=2, seed=2)
    return runner.run_sit_down_trial(trial_set, 1)


def test_the_runner_trial_is_the_batch_trial_of_the_same_seed_and_index(
        trace: batch.Trace) -> None:
    # run_sit_down_trial draws trial i as batch.sit_down_trials does (the i-th child seed).
    reference = batch.sit_down_trials(SESSION, count=2, seed=2,
                                      profiles=('p1_paper002_female',), progress=False)[1]
    assert reference.conditions == trace.conditions
    for knee in outcomes.KNEES:
        assert np.array_equal(reference.angles[knee], trace.angles[knee])
    assert np.array_equal(reference.delivered_pw_us, trace.delivered_pw_us)


def test_seat_contact_velocity_is_the_faster_knee_at_the_first_loaded_period(
        trace: batch.Trace) -> None:
    first = int(np.flatnonzero(trace.seat_force_n[:, 1] > 1.0)[0])
    assert first > 0 and trace.seated_at_s is not None
    expected = max(abs(trace.velocities[k][first]) for k in outcomes.KNEES)
    assert outcomes.seat_contact_velocity_deg_s(trace) == pytest.approx(math.degrees(expected))
    # Slow the right knee's reading at contact down, speed the left one up: the left counts.
    left_knee = outcomes.KNEES[0]
    left = trace.velocities[left_knee].copy()
    left[first] = 3.0
    edited = dataclasses.replace(trace, velocities={**trace.velocities, left_knee: left})
    assert outcomes.seat_contact_velocity_deg_s(edited) == pytest.approx(math.degrees(3.0))


def test_no_seat_contact_gives_nan_and_no_force(trace: batch.Trace) -> None:
    unloaded = dataclasses.replace(trace, seat_force_n=np.zeros_like(trace.seat_force_n))
    assert math.isnan(outcomes.seat_contact_velocity_deg_s(unloaded))
    assert outcomes.peak_seat_force_n(unloaded) == 0.0
    assert outcomes.peak_seat_force_n(trace) == pytest.approx(trace.seat_force_n[:, 1].max())


def knee_path(trace: batch.Trace, degrees: np.ndarray) -> batch.Trace:
    """Return ``trace`` with both knees following ``degrees`` (same length as the trace)."""
    path = np.radians(degrees)
    return dataclasses.replace(trace, angles={**trace.angles,
                                              **{knee: path.copy() for knee in outcomes.KNEES}})


def test_re_extension_is_the_largest_drop_below_the_flexion_reached(
        trace: batch.Trace) -> None:
    n = len(trace.t)
    start = trace.phase.index(next(p for p in trace.phase if p != STANDING))
    end = int(np.searchsorted(trace.t, trace.seated_at_s))
    # Flex to 40, back to 28 (12 deg of re-extension), on to 90 and stay.
    profile = np.interp(np.arange(n), [start, start + 50, start + 70, end, n - 1],
                        [0.0, 40.0, 28.0, 90.0, 90.0])
    assert outcomes.re_extension_deg(knee_path(trace, profile)) == pytest.approx(12.0)
    # A monotonic descent has none; a drop before the request or after seating is not counted.
    steady = np.interp(np.arange(n), [start, end, n - 1], [0.0, 90.0, 90.0])
    assert outcomes.re_extension_deg(knee_path(trace, steady)) == pytest.approx(0.0)
    outside = steady.copy()
    outside[:start] = np.linspace(20.0, 0.0, start)     # extending while still standing
    outside[end + 5:] = 80.0                             # settling back once seated
    assert outcomes.re_extension_deg(knee_path(trace, outside)) == pytest.approx(0.0)
    # The larger of the two knees counts.
    right = steady.copy()
    right[start + 30:start + 40] -= 7.0
    both = knee_path(trace, steady)
    both = dataclasses.replace(both, angles={**both.angles,
                                             outcomes.KNEES[1]: np.radians(right)})
    assert outcomes.re_extension_deg(both) == pytest.approx(7.0, abs=0.5)


def test_outcomes_of_the_real_trial_agree_with_its_trace(trace: batch.Trace) -> None:
    measured = outcomes.sit_down_outcomes(trace)
    assert measured['seated'] == 1.0
    assert measured['knee_end_velocity_deg_s'] > 0.0
    angle = np.degrees(trace.angles[outcomes.KNEES[0]])
    assert angle[-1] > 80.0    # ended near the seated knee angle
    assert 0.0 <= measured['re_extension_deg'] < angle.max() - angle.min()
