"""Raw sensor encoding (contract calibration inverse) and the forces behind the insoles."""

import math

from fes_common.contract import SIDES
from fes_plant_sim import plant as pl
from fes_plant_sim import sensors
from fes_plant_sim.patient import load_named
import numpy as np
import pytest

G = 9.81


@pytest.mark.parametrize('board', sorted(sensors.BOARDS))
def test_encode_inverts_the_default_calibration(board: str) -> None:
    spec = sensors.BOARDS[board]
    low = spec.gain * spec.low + spec.offset
    high = spec.gain * spec.high + spec.offset
    values = np.linspace(low, high, 101)
    counts = sensors.encode(spec, values, None)
    assert np.all(np.abs(sensors.decode(spec, counts) - values) <= spec.gain / 2 + 1e-9)
    # Out of range saturates at the ADC limits instead of wrapping.
    assert sensors.encode(spec, np.array([low - 10 * abs(high), high + 10 * abs(high)]),
                          None).tolist() == [spec.low, spec.high]


def test_contract_counts_at_known_points() -> None:
    gon = sensors.BOARDS['goniometer']
    assert sensors.encode(gon, np.array([-math.pi, 0.0, math.pi]), None).tolist() == \
        [0, 32768, 65535]   # 0 rad is half-way (32767.5 rounds to even)
    handle = sensors.BOARDS['handle']
    assert sensors.encode(handle, np.array([-1000.0, 1000.0]), None).tolist() == [0, 4095]
    gyro = sensors.BOARDS['gyro']
    assert sensors.encode(gyro, np.array([math.radians(2000.0)]), None).tolist() == [32767]


def test_noise_has_the_stated_spread() -> None:
    spec = sensors.BOARDS['insole']
    rng = np.random.default_rng(0)
    counts = sensors.encode(spec, np.full(20000, 500.0), rng)
    spread = np.std(sensors.decode(spec, counts))
    assert spread == pytest.approx(math.hypot(spec.noise_sd, spec.gain / math.sqrt(12)),
                                   rel=0.05)


def test_sample_offsets_follow_the_board_rates() -> None:
    assert sensors.sample_offsets('gyro', 0.01) == (0.0, 0.005)
    assert sensors.sample_offsets('goniometer', 0.01) == (0.0,)


def _settled(posture: str, pw: float, share: float) -> pl.Plant:
    plant = pl.Plant(load_named('p1_paper002_female'),
                     conditions=pl.TrialConditions(arm_share=share))
    plant.reset(posture)
    # Standing: paper 002's standing pattern (quadriceps 320 us, gluteals 250 us).
    gluteal = 250.0 if pw > 0.0 else 0.0
    plant.set_stimulation([pw, 0, gluteal, 0, pw, 0, gluteal, 0], [110.0] * 8)
    plant.muscles.settle()
    plant.advance(2.0)
    return plant


@pytest.mark.parametrize('posture, pw', [('standing', 320.0), ('seated', 0.0)])
def test_feet_seat_and_hands_carry_the_body_weight_at_rest(posture: str, pw: float) -> None:
    plant = _settled(posture, pw, 0.3)
    assert np.max(np.abs(plant.v)) < 0.02
    cells = plant.insole_forces()
    feet = float(np.sum(cells))
    hands = plant.handle_forces()
    vertical = feet + hands[2] + hands[5] + plant.seat_force[1]
    assert vertical == pytest.approx(plant.body.total_mass_kg * G, rel=0.01)
    # The insole cells carry each foot's own floor force.
    reaction = plant.ground_reaction()
    assert [cells[:3].sum(), cells[3:].sum()] == pytest.approx(reaction[:, 1].tolist())
    share = 0.3 * plant.profile.mass_kg * G
    if posture == 'standing':
        assert hands[2] + hands[5] == pytest.approx(share, rel=0.05)
        assert plant.seat_force[1] == 0.0
        assert feet > 0.5 * plant.body.total_mass_kg * G
    else:
        # Seated the shoulders are near the arms' reach: the push fades (never exceeds it).
        assert 0.0 < hands[2] + hands[5] <= share * 1.001
        assert plant.seat_force[1] > 0.4 * plant.body.total_mass_kg * G


@pytest.mark.parametrize('ankle_deg', [-4.0, 0.0, 4.0])
def test_the_insole_cells_split_each_foot_s_load_at_its_centre_of_pressure(
        ankle_deg: float) -> None:
    # Standing, at three ankle angles (each loads the cells differently).
    plant = pl.Plant(load_named('p1_paper002_female'))
    upright = plant.standing_posture()
    upright[[plant.index['ankle_left'], plant.index['ankle_right']]] = math.radians(ankle_deg)
    plant.reset(q=upright)
    cells = plant.insole_forces().reshape(len(SIDES), 3)
    reaction = plant.ground_reaction()
    points = plant.points()
    between = 0
    for foot, side in enumerate(SIDES):
        fz, cop = reaction[foot, 1], reaction[foot, 2]
        assert cells[foot].sum() == pytest.approx(fz)
        assert cells[foot, 1] == cells[foot, 2]         # the 1st and 5th metatarsal cells
        # Where the COP lies along the sole, from the named heel and ball points; the load
        # goes linearly from the heel cell to the forefoot cells over the span between them.
        heel, ball = points[f'heel_{side}'][0], points[f'ball_{side}'][0]
        along = pl.HEEL_CONTACT_M + (cop - heel) / (ball - heel) * (
            plant.body.ball_x_m - plant.body.heel_x_m)
        fore = (cells[foot, 1] + cells[foot, 2]) / fz
        if 0.0 < fore < 1.0:
            between += 1
            assert pl.HEEL_CELL_M + fore * (pl.FORE_CELL_M - pl.HEEL_CELL_M) == \
                pytest.approx(along, abs=1e-9)
    assert between == len(SIDES)


def test_gyro_reads_the_segment_rates() -> None:
    plant = pl.Plant(load_named('p3_paper000'))
    v = np.zeros(12)
    rates = {'pelvis_pitch': 0.4, 'hip_left': 0.3, 'knee_left': -0.2, 'ankle_left': 0.1,
             'hip_right': -0.5, 'knee_right': 0.6, 'ankle_right': 0.0}
    for name, rate in rates.items():
        v[plant.index[name]] = rate
    plant.reset(q=plant.posture(0.1, 0.5, 0.6), v=v)
    values = sensors.true_values('gyro', plant).reshape(7, 3)
    # Hip flexion swings the thigh forward (about -y), knee flexion the shank back (+y),
    # dorsiflexion lifts the toes (foot about -y relative to the shank).
    expected = [0.4]
    for side in ('left', 'right'):
        thigh = 0.4 - rates[f'hip_{side}']
        shank = thigh + rates[f'knee_{side}']
        expected += [thigh, shank, shank - rates[f'ankle_{side}']]
    assert values[:, 1].tolist() == pytest.approx(expected)
    assert np.all(values[:, [0, 2]] == 0.0)
