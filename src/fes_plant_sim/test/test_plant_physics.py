"""Physics checks of the sit-stand plant (issue 4, "Must show" 2)."""

import math

from fes_plant_sim import plant as pl
from fes_plant_sim.body import AXIS_SIGN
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
def p3():
    return load_named('p3_paper000')


def com_positions(plant: pl.Plant, q: np.ndarray) -> list:
    """Return (x, z, mass) of each link's COM by hand, from the link table (not Pinocchio)."""
    pts = plant.points(q)
    starts = ('ankle', 'knee', 'hip', 'shoulder')
    result = []
    for link, start, phi in zip(plant.body.links, starts, plant.absolute_angles(q)):
        x0, z0 = pts[start]
        result.append((x0 + link.com_m * math.sin(phi), z0 + link.com_m * math.cos(phi),
                       link.mass_kg))
    return result


def hand_gravity_torques(plant: pl.Plant, q: np.ndarray) -> np.ndarray:
    """Return the joint torques that hold q against gravity, from the COMs by hand."""
    pts = plant.points(q)
    coms = com_positions(plant, q)
    torques = []
    for j, joint in enumerate(('ankle', 'knee', 'hip', 'shoulder')):
        jx = pts[joint][0]
        # Gravity moment about +y of the links above joint j is sum m g (x_com - x_joint);
        # the holding torque cancels it, expressed along the joint's axis sign.
        moment = sum(m * G * (x - jx) for x, _, m in coms[j:])
        torques.append(-AXIS_SIGN[j] * moment)
    return np.array(torques)


@pytest.mark.parametrize('q', [[0.02, 0.03, 0.04, 0.0], [0.0, 1.5708, 1.72, 0.0],
                               [0.3, 0.9, 0.6, -0.2]])
def test_gravity_torques_equal_an_independent_computation(p3, q) -> None:
    plant = pl.Plant(p3, NOTHING)
    q = np.array(q)
    # The URDF carries 10 significant digits.
    assert plant.gravity_torques(q) == pytest.approx(hand_gravity_torques(plant, q), rel=1e-8)


def test_hand_gravity_torques_hold_standing_still(p3) -> None:
    plant = pl.Plant(p3, NOTHING)
    q0 = plant.standing_posture()
    plant.reset(q=q0)
    hold = hand_gravity_torques(plant, q0)
    # Apply the holding torques as the only generalised force: no acceleration, and half a
    # second later the (unstable, inverted) posture has not moved.
    first = pin.aba(plant.model, plant.data, plant.q, plant.v, hold)
    assert np.max(np.abs(first)) < 1e-7
    for _ in range(50):
        a = pin.aba(plant.model, plant.data, plant.q, plant.v, hold)
        plant.v = plant.v + 0.01 * a
        plant.q = plant.q + 0.01 * plant.v
    assert plant.q == pytest.approx(q0, abs=1e-6)
    # And without them the posture is not static (the check can fail).
    assert np.max(np.abs(pin.aba(plant.model, plant.data, q0, np.zeros(4), np.zeros(4)))) > 0.1


def test_potential_energy_matches_the_link_table(p3) -> None:
    plant = pl.Plant(p3, NOTHING)
    q = np.array([0.3, 0.9, 0.6, -0.2])
    # The fixed foot belongs to Pinocchio's universe body and carries no potential energy.
    by_hand = sum(m * G * z for _, z, m in com_positions(plant, q))
    potential = pin.computePotentialEnergy(plant.model, plant.data, q)
    assert potential == pytest.approx(by_hand, rel=1e-8)


@pytest.mark.parametrize('q0', [[0.02, 0.03, 0.04, 0.0], [0.0, 1.5708, 1.7, 0.0]])
def test_energy_drift_below_half_a_percent_over_5_s(p3, q0) -> None:
    # Muscles, damping and contacts (seat, arms) off; the passive joint moments are elastic
    # (conservative) and their potential energy is part of Plant.energy().
    plant = pl.Plant(p3, CONSERVATIVE)
    plant.reset(q=q0)
    start = plant.energy()
    energies = []
    travel = 0.0
    for _ in range(500):
        q_before = plant.q.copy()
        plant.advance(0.01)
        travel += float(np.sum(np.abs(plant.q - q_before)))
        energies.append(plant.energy())
    drift = np.max(np.abs(np.array(energies) - start)) / abs(start)
    assert drift < 0.005
    assert travel > 3.0   # the body really moved (fell and swung), not a trivial rest


def test_released_from_standing_without_stimulation_ends_on_the_seat(p3) -> None:
    for share in (0.1, 0.3, 0.5):
        plant = pl.Plant(p3, conditions=pl.TrialConditions(arm_share=share))
        plant.reset('standing')
        plant.advance(5.0)
        hip_x, hip_z = plant.points()['hip']
        assert plant.seat_force[1] > 0.2 * p3.mass_kg * G, share
        assert hip_x < p3.environment.seat_front_m
        assert abs(hip_z - plant.seated_hip_z) < 0.03
        assert np.max(np.abs(plant.v)) < 0.05
        assert plant.q[1] > math.radians(80)


def _stand_up(profile, pulse_width_us: float, share: float = 0.3) -> pl.Plant:
    plant = pl.Plant(profile, conditions=pl.TrialConditions(arm_share=share))
    plant.reset('seated')
    plant.advance(1.0)
    for step in range(400):
        ramp = min(1.0, step / 100.0)   # open-loop ramp to full over 1 s (paper 002 II.D)
        pw = pulse_width_us * ramp
        plant.set_stimulation([pw, 0, 0, 0, pw, 0, 0, 0], [110.0] * 8)
        plant.advance(0.01)
    return plant


def test_full_quadriceps_and_arm_support_reach_standing(p3) -> None:
    full = max(p3.muscles[m].saturation_pw_us for m in ('quadriceps_left', 'quadriceps_right'))
    plant = _stand_up(p3, full + 20.0)
    assert plant.q[1] < math.radians(10)              # knee extended
    assert abs(plant.q[2]) < math.radians(20)         # hip nearly straight
    assert plant.points()['hip'][1] > 0.97 * plant.standing_hip_z
    assert plant.points()['head_top'][1] > 0.97 * p3.height_m
    assert plant.seat_force[1] == 0.0
    assert np.max(np.abs(plant.v)) < 0.1


def test_arm_support_alone_does_not_stand_the_patient(p3) -> None:
    plant = _stand_up(p3, 0.0)
    assert plant.q[1] > math.radians(70)
    assert plant.seat_force[1] > 0.0


def _point_jacobian(plant: pl.Plant, q: np.ndarray, link_joint: str, along_m: float):
    """Return Pinocchio's 6 x 4 world-aligned Jacobian of a point ``along_m`` up a link."""
    model = plant.model.copy()
    joint = model.getJointId(link_joint)
    placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, along_m]))
    frame = model.addFrame(pin.Frame('probe', joint, 0, placement, pin.FrameType.OP_FRAME))
    data = model.createData()
    return pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)


def test_arm_and_tether_generalised_forces_equal_the_jacobian_transpose(p3) -> None:
    options = pl.PlantOptions(muscles=False, passive=False, seat=False, spasticity=False)
    plant = pl.Plant(p3, options, pl.TrialConditions(arm_share=0.4))
    q = np.array([0.05, 0.4, 0.5, 0.1])   # shoulders within the arms' reach
    plant.reset(q=q, v=[0.1, -0.2, 0.3, 0.0])
    plant._update_slow(0.01)
    fx, fz = plant.arm_force
    assert fz > 0.0 and plant.arm_moment != 0.0
    jac = _point_jacobian(plant, q, 'hip', p3.segments.trunk_m)   # the shoulder
    expected = jac[:3].T @ np.array([fx, 0.0, fz]) + jac[3:].T @ np.array(
        [0.0, plant.arm_moment, 0.0])
    assert plant._tau_slow == pytest.approx(expected.tolist(), abs=1e-9)
    # The taut-arm (tether) force at the shoulder, pulled far from the handles.
    q_far = np.array([-0.3, 0.2, -0.2, 0.0])
    tau = [0.0] * 4
    force = plant._tether(q_far.tolist(), [0.0] * 4, tau)
    assert math.hypot(*force) > 0.0
    jac = _point_jacobian(plant, q_far, 'hip', p3.segments.trunk_m)
    assert tau == pytest.approx((jac[:3].T @ np.array([force[0], 0.0, force[1]])).tolist())


def test_seat_generalised_forces_equal_the_jacobian_transpose(p3) -> None:
    plant = pl.Plant(p3, NOTHING)
    q = np.array([0.0, 1.5708, 1.7, 0.0])
    # Lower the seated body 2 cm into the cushion by raising the seat.
    env = p3.environment
    plant._seat_pack = (env.seat_height_m + 0.02, env.seat_front_m, env.seat_stiffness_n_m, 0.0)
    tau = [0.0] * 4
    plant._seat(q.tolist(), [0.0] * 4, tau)
    assert plant.points(q)['hip'][1] < env.seat_height_m + 0.02 + pl.SEAT_TISSUE_M
    expected = np.zeros(4)
    link = p3.segments.thigh_m
    for fraction in pl.SEAT_POINTS:
        # Each contact point is on the thigh, SEAT_TISSUE_M below its axis: in the thigh
        # frame at x = -tissue, z = fraction * length; its force is the spring's alone here.
        model = plant.model.copy()
        placement = pin.SE3(np.eye(3), np.array([-pl.SEAT_TISSUE_M, 0.0, fraction * link]))
        frame = model.addFrame(pin.Frame('p', model.getJointId('knee'), 0, placement,
                                         pin.FrameType.OP_FRAME))
        data = model.createData()
        jac = pin.computeFrameJacobian(model, data, q, frame, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacements(model, data)
        depth = env.seat_height_m + 0.02 - data.oMf[frame].translation[2]
        if depth > 0.0:
            expected += jac[:3].T @ np.array([0.0, 0.0, env.seat_stiffness_n_m * depth])
    assert np.any(expected != 0.0)
    assert tau == pytest.approx(expected.tolist(), rel=1e-9)


def test_arm_support_reacts_to_fast_knee_flexion(p3) -> None:
    peaks = {}
    for scale in (0.0, 1.0):
        plant = pl.Plant(p3, conditions=pl.TrialConditions(arm_share=0.3,
                                                           arm_reaction_scale=scale))
        plant.reset('standing')   # no stimulation: the knees buckle fast
        shares = []
        for _ in range(150):
            plant.advance(0.01)
            shares.append(plant.arm_share)
        peaks[scale] = max(shares)
    assert peaks[0.0] == pytest.approx(0.3)
    arm = p3.arm_effort
    assert 0.3 + 0.05 < peaks[1.0] <= arm.share_max
