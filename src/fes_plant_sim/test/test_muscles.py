"""Muscle model against the meaning of its parameters."""

import math

from fes_common.contract import MUSCLES
from fes_plant_sim import muscle_curves
from fes_plant_sim import muscles as mu
from fes_plant_sim import plant as pl
from fes_plant_sim.patient import load_named
import numpy as np
import pytest

THRESHOLD, SATURATION, REFERENCE = 100.0, 300.0, 110.0


@pytest.fixture(scope='module')
def p3():
    return load_named('p3_paper000')


def _r(pw, current=REFERENCE):
    pw = np.atleast_1d(np.asarray(pw, float))
    return mu.recruitment(pw, np.full_like(pw, current), THRESHOLD, SATURATION, REFERENCE)


def test_recruitment_zero_below_threshold_one_above_saturation_monotonic_between() -> None:
    assert np.all(_r([0.0, 50.0, 99.9, 100.0]) == 0.0)
    assert np.all(_r([300.0, 350.0, 500.0]) == 1.0)
    between = np.linspace(100.5, 299.5, 200)
    values = _r(between)
    assert np.all(np.diff(values) > 0.0)
    assert np.all((values > 0.0) & (values < 1.0))
    # Smoothstep: half-way in pulse width is half recruitment.
    assert _r(200.0)[0] == pytest.approx(0.5)


def test_recruitment_scales_with_charge() -> None:
    # At half the reference current the same recruitment needs twice the pulse width.
    for pw in (120.0, 150.0, 140.0):
        assert _r(pw * 2.0, REFERENCE / 2.0)[0] == pytest.approx(_r(pw)[0])
    assert _r(400.0, 0.0)[0] == 0.0


def test_frequency_factor_one_at_reference_zero_without_pulses() -> None:
    assert mu.frequency_factor(25.0, 1, 12.0, 25.0) == pytest.approx(1.0)
    assert mu.frequency_factor(25.0, 0, 12.0, 25.0) == 0.0
    assert mu.frequency_factor(0.0, 1, 12.0, 25.0) == 0.0
    f = mu.frequency_factor(np.array([5.0, 10.0, 20.0, 40.0]), np.ones(4), 12.0, 25.0)
    assert np.all(np.diff(f) > 0.0)
    assert mu.frequency_factor(20.0, 2, 12.0, 25.0) == pytest.approx(
        mu.frequency_factor(30.0, 1, 12.0, 25.0))


def test_torque_angle_peaks_at_the_optimum() -> None:
    angles = np.linspace(-1.0, 3.0, 401)
    f = mu.torque_angle(angles, 1.0, 0.8)
    assert angles[np.argmax(f)] == pytest.approx(1.0)
    assert mu.torque_angle(1.0, 1.0, 0.8) == 1.0
    assert mu.torque_angle(1.8, 1.0, 0.8) == pytest.approx(math.exp(-1.0))


def test_torque_velocity_hill_and_lengthening() -> None:
    assert mu.torque_velocity(0.0, 10.0) == pytest.approx(1.0)
    assert mu.torque_velocity(10.0, 10.0) == pytest.approx(0.0)
    assert mu.torque_velocity(15.0, 10.0) == 0.0
    # Hill's hyperbola with a/F0 = 0.25 at a fifth of v_max: (1 - 0.2) / (1 + 0.8).
    assert mu.torque_velocity(2.0, 10.0) == pytest.approx(0.8 / 1.8)
    v = np.linspace(-30.0, 10.0, 400)
    f = mu.torque_velocity(v, 10.0)
    assert np.all(np.diff(f) <= 0.0)
    assert f[0] > 1.75 and np.all(f < mu.ECCENTRIC_ASYMPTOTE)


def test_activation_follows_the_time_constants_and_fatigue_the_riener_model(p3) -> None:
    muscles = mu.MuscleSet(p3.muscles, p3.reference_current_ma)
    muscles.drive = np.ones(len(MUSCLES))
    tau = muscles.tau_act[0]
    steps = 1000
    for _ in range(steps):
        muscles.update(tau / steps)
    assert muscles.activation[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-6)
    # Full activation for 20 s: f = f_min + (1 - f_min) exp(-t / T_fat) (activation ~1 after
    # the first half second; allow for that lag and Euler steps).
    for _ in range(2000):
        muscles.update(0.01)
    f_min, t_fat = muscles.min_fitness[0], muscles.fatigue_time[0]
    expected = f_min + (1.0 - f_min) * math.exp(-(20.0 + tau) / t_fat)
    assert muscles.fitness[0] == pytest.approx(expected, abs=0.01)
    # Rest recovers towards 1 with T_rec.
    muscles.drive = np.zeros(len(MUSCLES))
    before = muscles.fitness[0]
    for _ in range(1000):
        muscles.update(0.01)
    assert before < muscles.fitness[0] < 1.0


def test_fast_torque_path_equals_the_vectorised_formula(p3) -> None:
    muscles = mu.MuscleSet(p3.muscles, p3.reference_current_ma)
    rng = np.random.default_rng(1)
    for _ in range(20):
        muscles.activation = rng.uniform(0.0, 1.0, len(MUSCLES))
        muscles.fitness = rng.uniform(0.3, 1.0, len(MUSCLES))
        q = rng.uniform(-0.2, 2.0, 6)
        v = rng.uniform(-8.0, 8.0, 6)
        assert muscles.joint_torques(q, v) == pytest.approx(
            muscles.action @ muscles.muscle_torques(q, v), rel=1e-12)


def test_damping_is_the_slope_of_the_torque_velocity_factor(p3) -> None:
    muscles = mu.MuscleSet(p3.muscles, p3.reference_current_ma)
    muscles.activation = np.full(len(MUSCLES), 0.8)
    q = np.full(6, 0.7)
    for speed in (-3.0, -0.5, 0.5, 3.0):
        v = np.full(6, speed)
        step = 1e-6
        slope = [(muscles.muscle_torques(q, v + step * e) - muscles.muscle_torques(
            q, v - step * e)) / (2 * step) for e in np.eye(6)]
        # -d(torque of muscle i)/d(velocity of its main joint), times its action's sign: the
        # resistance to moving the joint the way the muscle moves it.
        along = np.array([-slope[j][i] * muscles.main_sign[i]
                          for i, j in enumerate(muscles.angle_index)])
        assert muscles.damping(q, v) == pytest.approx(along, rel=1e-5)
        assert np.all(muscles.damping(q, v) >= 0.0)


def test_channels_drive_their_muscles_only(p3) -> None:
    plant = pl.Plant(p3)
    knee, hip = plant.index['knee_left'], plant.index['hip_left']
    plant.set_stimulation([400, 0, 0, 0, 0, 0, 0, 0], [110.0] * 8)
    drive = dict(zip(MUSCLES, plant.muscles.drive))
    assert drive['quadriceps_left'] == pytest.approx(1.0)
    assert all(v == 0.0 for k, v in drive.items() if k != 'quadriceps_left')
    plant.muscles.settle()
    q = plant.posture(0.0, 1.0, 0.5)
    tau = plant.muscles.joint_torques(q, np.zeros(12))
    assert tau[knee] < 0.0 and np.count_nonzero(tau) == 1   # left knee extension only
    plant.set_stimulation([0, 0, 0, 0, 0, 0, 400, 0], [110.0] * 8)
    plant.muscles.settle()
    tau = plant.muscles.joint_torques(q, np.zeros(12))
    assert tau[plant.index['hip_right']] < 0.0 and np.count_nonzero(tau) == 1
    assert tau[hip] == 0.0   # the right gluteal leaves the left hip alone


def test_knee_flexor_spasticity_needs_velocity_over_threshold(p3) -> None:
    threshold = min(p3.spasticity[s].velocity_threshold_rad_s for s in ('left', 'right'))
    for speed, spastic in ((0.5 * threshold, False), (3.0 * threshold, True)):
        plant = pl.Plant(p3, pl.PlantOptions(muscles=False, seat=False, arms=False))
        v = np.zeros(12)
        v[plant.index['knee_left']] = speed
        plant.reset(q=plant.posture(0.0, 0.8, 0.8), v=v)
        plant._update_slow(0.05)
        assert bool(plant._tau_slow[plant.index['knee_left']] > 0.0) is spastic
        # Each side's spasm follows its own knee: the right one did not move.
        assert plant._tau_slow[plant.index['knee_right']] == 0.0


def test_curves_command_writes_the_figures(tmp_path) -> None:
    paths = muscle_curves.draw('p3_paper000', tmp_path)
    assert [p.name for p in paths] == ['muscle_recruitment.png', 'muscle_torque_factors.png']
    for path in paths:
        assert path.read_bytes()[:4] == b'\x89PNG'


def test_set_stimulation_equals_the_vectorised_formulas(p3) -> None:
    muscles = mu.MuscleSet(p3.muscles, p3.reference_current_ma)
    rng = np.random.default_rng(2)
    for _ in range(50):
        pw = rng.uniform(0.0, 500.0, 6)
        cur = rng.uniform(0.0, 130.0, 6)
        freq = rng.uniform(0.0, 50.0, 6)
        per = rng.integers(0, 4, 6).astype(float)
        muscles.set_stimulation(pw.tolist(), cur.tolist(), freq.tolist(), per.tolist())
        expected = mu.recruitment(pw, cur, muscles.threshold, muscles.saturation,
                                  p3.reference_current_ma) * mu.frequency_factor(
            freq, per, muscles.half_hz, muscles.reference_hz)
        assert muscles.drive == pytest.approx(expected, rel=1e-12, abs=1e-15)
