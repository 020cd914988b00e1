"""Physics checks of the two-legged sit-stand plant."""

import math

from fes_plant_sim import plant as pl
from fes_plant_sim.patient import load_named
import numpy as np
import pinocchio as pin
import pytest

G = 9.81
CONSERVATIVE = pl.PlantOptions(muscles=False, damping=False, seat=False, arms=False,
                               spasticity=False)
NOTHING = pl.PlantOptions(muscles=False, passive=False, damping=False, seat=False, arms=False,
                          spasticity=False)


@pytest.fixture(scope='module')
def p1():
    return load_named('p1_paper002_female')


def _rot(psi: float, x: float, z: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([x * c + z * s, -x * s + z * c])


def hand_masses(plant: pl.Plant, q: np.ndarray) -> list:
    """Return (mass, x, z) of every body's COM, by hand from the link table (not Pinocchio)."""
    b, i = plant.body, plant.index
    origin, pitch = np.array([q[i['pelvis_x']], q[i['pelvis_z']]]), q[i['pelvis_pitch']]
    shoulder = origin + _rot(pitch, 0.0, b.trunk.length_m)
    result = [(b.trunk.mass_kg, *(origin + _rot(pitch, b.trunk.com_x_m, b.trunk.com_z_m))),
              (b.head.mass_kg, *(shoulder + _rot(pitch + q[i['neck']], 0.0, b.head.com_z_m)))]
    for side in ('left', 'right'):
        hip = origin + _rot(pitch, 0.0, q[i[f'obliquity_{side}']])
        thigh = pitch - q[i[f'hip_{side}']]
        shank = thigh + q[i[f'knee_{side}']]
        foot = shank - q[i[f'ankle_{side}']]
        knee = hip + _rot(thigh, 0.0, -b.thigh.length_m)
        ankle = knee + _rot(shank, 0.0, -b.shank.length_m)
        for mass, start, angle, link in ((0.5 * b.pelvis_mass_kg, hip, 0.0, None),
                                         (b.thigh.mass_kg, hip, thigh, b.thigh),
                                         (b.shank.mass_kg, knee, shank, b.shank),
                                         (b.foot.mass_kg, ankle, foot, b.foot)):
            offset = _rot(angle, link.com_x_m, link.com_z_m) if link else np.zeros(2)
            result.append((mass, *(start + offset)))
    return result


def hand_potential(plant: pl.Plant, q: np.ndarray) -> float:
    return sum(m * G * z for m, _, z in hand_masses(plant, q))


QS = [np.array([0.1, 0.9, 0.05, 0.0, 0.0, 0.03, 0.05, 0.02, 0.0, 0.03, 0.05, 0.02]),
      np.array([-0.3, 0.5, 0.2, -0.3, 0.02, 1.7, 1.5, 0.1, -0.02, 1.5, 1.7, -0.2]),
      np.array([0.0, 0.7, -0.4, 0.5, -0.05, 0.6, 0.9, -0.6, 0.05, 0.2, 0.4, 0.3])]


@pytest.mark.parametrize('q', QS)
def test_gravity_torques_equal_an_independent_computation(p1, q) -> None:
    plant = pl.Plant(p1, NOTHING)
    # The gradient of the potential energy computed by hand from the link table.
    by_hand = np.array([(hand_potential(plant, q + d) - hand_potential(plant, q - d)) / 2e-6
                        for d in np.eye(12) * 1e-6])
    assert plant.gravity_torques(q) == pytest.approx(by_hand, rel=1e-6, abs=1e-6)
    assert pin.computePotentialEnergy(plant.model, plant.data, q) == pytest.approx(
        hand_potential(plant, q), rel=1e-10)
    # The pelvis's vertical gravity force is the whole body's weight.
    assert plant.gravity_torques(q)[plant.index['pelvis_z']] == pytest.approx(p1.mass_kg * G)


def _energy_drift(plant: pl.Plant, seconds: float) -> tuple:
    start = plant.energy()
    energies, travel = [], 0.0
    for _ in range(int(seconds / 0.01)):
        before = plant.q.copy()
        plant.advance(0.01)
        travel += float(np.sum(np.abs(plant.q - before)))
        energies.append(plant.energy())
    return np.max(np.abs(np.array(energies) - start)) / abs(start), travel


def test_energy_on_the_floor_is_kept_while_the_feet_hold_and_never_gained(p1) -> None:
    # Muscles, damping, seat and arms off; the passive joint moments are elastic and their
    # energy counted. Released from standing the body folds violently: while both feet hold,
    # the rigid contacts do no work and the energy stays; afterwards the feet lift (no work)
    # and land (plastic impacts take energy out), so it never rises above the start.
    plant = pl.Plant(p1, CONSERVATIVE)
    plant.reset('standing')
    start = plant.energy()
    held, highest, travel = None, start, 0.0
    for _ in range(150):
        before = plant.q.copy()
        plant.advance(0.01)
        travel += float(np.sum(np.abs(plant.q - before)))
        highest = max(highest, plant.energy())
        if held is None and plant.soles.lift_offs + plant.soles.landings > 0:
            held = (travel, abs(plant.energy() - start) / abs(start))
    assert held is not None and held[0] > 1.0 and held[1] < 0.005
    assert plant.soles.landings > 0 and plant.energy() < start
    assert (highest - start) / abs(start) < 0.005


def test_energy_drift_in_the_air_below_half_a_percent(p1) -> None:
    # No floor: the body falls and swings freely; kinetic + potential + elastic is conserved.
    plant = pl.Plant(p1, pl.PlantOptions(muscles=False, damping=False, seat=False, arms=False,
                                         spasticity=False, ground=False))
    v = np.zeros(12)
    v[plant.index['knee_left']], v[plant.index['hip_right']] = 3.0, -2.0
    plant.reset(q=QS[0], v=v)
    drift, travel = _energy_drift(plant, 2.0)
    assert travel > 2.0
    assert drift < 0.005


def test_at_rest_the_feet_seat_and_hands_carry_the_body_weight(p1) -> None:
    plant = pl.Plant(p1)
    plant.reset('seated')
    plant.advance(1.5)
    forces = plant.current_forces()
    total = forces.sole_normal.sum() + forces.seat_z.sum() + plant.hand_force()[1]
    assert total == pytest.approx(p1.mass_kg * G, rel=0.005)
    assert np.all(forces.sole_normal > 0.0) and forces.seat_z.sum() > 0.4 * p1.mass_kg * G
    assert np.max(np.abs(plant.v)) < 0.01


def test_released_from_standing_the_feet_lift_rather_than_pull_and_it_sits(p1) -> None:
    plant = pl.Plant(p1, conditions=pl.TrialConditions(arm_share=0.3))
    plant.reset('standing')
    lowest = math.inf
    # It lands in about 1.5 s, settles and pushes its hips back into their seated place.
    for _ in range(600):
        plant.advance(0.01)
        lowest = min(lowest, float(np.min(plant.forces.sole_normal)))
    # Never a pulling floor force, at any integration stage either.
    assert lowest >= 0.0 and plant.min_sole_force_n >= -1e-6
    assert plant.seat_force[1] > 0.3 * p1.mass_kg * G
    assert abs(plant.points()['pelvis'][1] - plant.seated_hip_z) < 0.03
    assert np.max(np.abs(plant.v)) < 0.05


def _stand_up(profile, pulse_width_us: float, share: float = 0.3, seconds: float = 4.0):
    plant = pl.Plant(profile, conditions=pl.TrialConditions(arm_share=share))
    plant.reset('seated')
    plant.advance(0.5)
    knee_torque = []
    for step in range(int(seconds / 0.01)):
        ramp = min(1.0, step / 200.0)   # open-loop ramp to full over 2 s (paper 002 II.D)
        pw = pulse_width_us * ramp
        plant.set_stimulation([pw, 0, 250 * ramp, 0, pw, 0, 250 * ramp, 0], [110.0] * 8)
        plant.advance(0.01)
        knee = plant.muscles.joint_torques(plant.q, plant.v)[plant.index['knee_left']]
        knee_torque.append(-knee)
    return plant, np.array(knee_torque)


def test_quadriceps_ramp_and_arm_support_stand_the_patient_with_credible_knee_torques(p1) -> None:
    plant, knee_torque = _stand_up(p1, 320.0)
    angles, _ = plant.joint_states()
    assert abs(angles['knee_left']) < math.radians(8) and abs(angles['knee_right']) < \
        math.radians(8)
    assert plant.points()['pelvis'][1] > 0.97 * plant.standing_hip_z
    assert plant.seat_force[1] == 0.0
    # A shortening quadriceps delivers less than its isometric maximum.
    assert np.max(knee_torque) < p1.muscles['quadriceps_left'].max_torque_nm


def test_arm_support_alone_does_not_stand_the_patient(p1) -> None:
    plant, _ = _stand_up(p1, 0.0, seconds=2.0)
    assert plant.q[plant.index['knee_left']] > math.radians(70)
    assert plant.seat_force[1] > 0.0


def _point_jacobian(plant: pl.Plant, q: np.ndarray, joint: str, x: float, z: float):
    """Return Pinocchio's 6 x 12 world-aligned Jacobian of a point on a joint's child link."""
    model = plant.model.copy()
    frame = model.addFrame(pin.Frame('probe', model.getJointId(joint), 0,
                                     pin.SE3(np.eye(3), np.array([x, 0.0, z])),
                                     pin.FrameType.OP_FRAME))
    data = model.createData()
    return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)


def test_arm_and_tether_generalised_forces_equal_the_jacobian_transpose(p1) -> None:
    options = pl.PlantOptions(muscles=False, passive=False, seat=False, spasticity=False)
    plant = pl.Plant(p1, options, pl.TrialConditions(arm_share=0.4))
    q = plant.posture(0.05, 0.4, 0.5)
    plant.reset(q=q, v=np.full(12, 0.1))
    plant._update_slow(0.01)
    fx, fz = plant.arm_force
    assert fz > 0.0 and plant.arm_moment != 0.0
    jac = _point_jacobian(plant, q, 'pelvis_pitch', 0.0, p1.segments.trunk_m)  # the shoulder
    expected = jac[:3].T @ np.array([fx, 0.0, fz]) + jac[3:].T @ np.array(
        [0.0, plant.arm_moment, 0.0])
    assert plant._tau_slow == pytest.approx(expected, abs=1e-9)
    # The taut-arm (tether) force at the shoulder, pulled far from the handles.
    q_far = plant.posture(-0.3, 0.2, -0.2)
    tau = np.zeros(12)
    force = plant._tether(q_far, np.zeros(12), tau)
    assert math.hypot(*force) > 0.0
    jac = _point_jacobian(plant, q_far, 'pelvis_pitch', 0.0, p1.segments.trunk_m)
    assert tau == pytest.approx(jac[:3].T @ np.array([force[0], 0.0, force[1]]))


def test_seat_generalised_forces_equal_the_jacobian_transpose(p1) -> None:
    plant = pl.Plant(p1, pl.PlantOptions(muscles=False, passive=False, damping=False,
                                         arms=False, spasticity=False, ground=False))
    q = plant.seated_posture()
    q[plant.index['pelvis_z']] -= 0.02      # 2 cm into the cushion
    plant.reset(q=q)
    a, extra = plant._evaluate(q, np.zeros(12))
    fx, fz = extra[2]
    assert np.all(fz[:2] > 0.0) and np.all(fz[2:] > 0.0)
    expected = np.zeros(12)
    for (link, leg, x, z), px, pz in zip(plant.contact_points[4:], fx, fz):
        jac = _point_jacobian(plant, q, f'hip_{("left", "right")[leg]}', x, z)
        expected += jac[:3].T @ np.array([px, 0.0, pz])
    # Without floor and arms the seat is the only force besides gravity and the obliquity
    # constraint's: M a + b - J_o^T lambda_o = J^T F.
    mass = pin.crba(plant.model, plant.data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    bias = pin.nonLinearEffects(plant.model, plant.data, q, np.zeros(12))
    obliquity = plant._obliquity_row[0] * extra[0][-1]
    assert mass @ a + bias - obliquity == pytest.approx(expected, abs=1e-8)


def test_arm_support_reacts_to_fast_knee_flexion(p1) -> None:
    peaks = {}
    for scale in (0.0, 1.0):
        plant = pl.Plant(p1, conditions=pl.TrialConditions(arm_share=0.3,
                                                           arm_reaction_scale=scale))
        plant.reset('standing')   # no stimulation: the knees buckle fast
        shares = []
        for _ in range(100):
            plant.advance(0.01)
            shares.append(plant.arm_share)
        peaks[scale] = max(shares)
    assert peaks[0.0] == pytest.approx(0.3)
    assert 0.3 + 0.05 < peaks[1.0] <= p1.arm_effort.share_max
