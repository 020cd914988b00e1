"""Two legs of their own: asymmetry, per-leg stimulation and the floor under each foot."""

import math
from typing import Mapping, Tuple

from fes_common.contract import MUSCLES
from fes_plant_sim import batch
from fes_plant_sim import plant as pl
from fes_plant_sim.patient import load_named
import numpy as np
import pytest

QUAD_ON_US, GLUTEAL_US = 320.0, 250.0   # paper 002 III.B


class RampDown:
    """Open-loop sit-down of each leg: its quadriceps and gluteal from the ON level to 0."""

    name = 'ramp_down'

    def __init__(self, left_s: float = 1.5, right_s: float = 1.5, hold_s: float = 0.5) -> None:
        self.ramps = (left_s, right_s)
        self.hold_s = hold_s

    def reset(self) -> None:
        """Nothing to reset."""

    def step(self, t_s: float, angles: Mapping[str, float],
             velocities: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        """Return each leg's ramp."""
        left, right = (min(1.0, max(0.0, 1.0 - (t_s - self.hold_s) / r)) for r in self.ramps)
        pw = np.array([QUAD_ON_US * left, 0, GLUTEAL_US * left, 0,
                       QUAD_ON_US * right, 0, GLUTEAL_US * right, 0])
        return pw, np.full(8, 110.0)


def _sit(controller, strength=(1.0,) * len(MUSCLES)) -> batch.Trace:
    conditions = pl.TrialConditions(arm_share=0.3, strength_scale=tuple(strength))
    return batch.run_trial(load_named('p1_paper002_female'), controller, 3.5,
                           conditions=conditions, stop_when_seated=True)


def _knees(trace: batch.Trace) -> Tuple[np.ndarray, np.ndarray]:
    return np.degrees(trace.angles['knee_left']), np.degrees(trace.angles['knee_right'])


@pytest.fixture(scope='module')
def nominal() -> batch.Trace:
    return _sit(RampDown())


def test_a_weak_left_quadriceps_bends_the_left_knee_more(nominal) -> None:
    weak = list((1.0,) * len(MUSCLES))
    weak[MUSCLES.index('quadriceps_left')] = 0.6
    trace = _sit(RampDown(), weak)
    left, right = _knees(trace)
    base_left, base_right = _knees(nominal)
    n = min(len(left), len(base_left))
    # The left-minus-right knee angle moves towards the weak left leg, by degrees.
    shift = (left[:n] - right[:n]) - (base_left[:n] - base_right[:n])
    assert np.max(shift) > 2.0 and np.min(shift) > -0.5
    assert np.max(np.abs(left - right)) > 1.0      # the two knees do differ
    # Both still end on the seat, nearly alike: the seat closes the chain again.
    assert trace.seated_at_s is not None and abs(left[-1] - right[-1]) < 1.0


def test_each_legs_own_ramp_changes_its_own_knee_most(nominal) -> None:
    base_left, base_right = _knees(nominal)
    for fast_left, own, other in ((True, 0, 1), (False, 1, 0)):
        trace = _sit(RampDown(left_s=0.75) if fast_left else RampDown(right_s=0.75))
        knees = _knees(trace)
        base = (base_left, base_right)
        n = min(len(knees[0]), len(base_left))
        change = [float(np.sqrt(np.mean((knees[k][:n] - base[k][:n]) ** 2))) for k in (0, 1)]
        assert change[own] > change[other] > 0.0, change
        # The faster-released knee leads its partner by more than ten degrees.
        assert np.max(knees[own] - knees[other]) > 10.0


def test_the_floor_only_pushes_and_each_foot_has_its_own_reaction(nominal) -> None:
    # Per-side floor forces at every period: never pulling, each foot its own load.
    assert np.all(nominal.sole_normal_n >= 0.0)
    left, right = nominal.sole_normal_n[:, :2].sum(axis=1), nominal.sole_normal_n[:, 2:].sum(
        axis=1)
    assert np.all(left > 0.0) and np.all(right > 0.0)
    assert np.max(np.abs(left - right)) > 1.0
    # The seat carries the body at the end, under both thighs.
    assert np.all(nominal.seat_side_n[-1] > 0.2 * 55.0 * 9.81 / 2)


def test_sit_down_outcome_is_measured_at_the_seat(nominal) -> None:
    index = nominal.seat_contact_index()
    assert index is not None and nominal.seat_force_n[index - 1, 1] <= 1.0
    speed = math.degrees(nominal.at_seat_contact('knee_left'))
    assert speed == pytest.approx(math.degrees(nominal.velocities['knee_left'][index]))
    assert speed > 0.0   # still flexing when the thighs touch
    assert nominal.peak_seat_force_n() == pytest.approx(np.max(nominal.seat_force_n[:, 1]))
    assert nominal.peak_seat_force_n() > 55.0 * 9.81 * 0.3
