"""Tests of paper 003's 12-DOF closed-chain model: masses, geometry and angle conventions."""

import math

from fes_plant_sim import anthropometry as anth
from fes_plant_sim.quiet_standing.model import (DOF_NAMES, PAPER_DOFS, PAPER_HEIGHT_M,
                                                PAPER_MASS_KG, QuietStandingModel)
import numpy as np
import pinocchio as pin
import pytest

MIRROR = np.diag([1.0, -1.0, 1.0])  # the sagittal-plane mirror (y -> -y)


@pytest.fixture(scope='module')
def standing() -> QuietStandingModel:
    return QuietStandingModel()


def _segment_rotations(standing: QuietStandingModel, q: np.ndarray) -> dict:
    """Return world rotations of thigh, shank and foot per leg, and of the HAT."""
    data = standing.model.createData()
    pin.forwardKinematics(standing.model, data, q)
    rot = {}
    names = list(standing.model.names)

    def joint(name: str) -> np.ndarray:
        return data.oMi[names.index(name)].rotation

    # Left tree (foot up): the body after each joint is the proximal one; right tree (HAT
    # down): the distal one.
    rot['foot_left'] = np.eye(3)
    rot['shank_left'] = joint('ankle_left')
    rot['thigh_left'] = joint('knee_left')
    rot['hat'] = joint('hip_left')
    rot['thigh_right'] = joint('hip_rotation_right')
    rot['shank_right'] = joint('knee_right')
    rot['foot_right'] = joint('ankle_inversion_right')
    return rot


def test_total_mass_is_body_mass_without_the_welded_left_foot(standing):
    # Winter's fractions of the HAT, two thighs, two shanks and two feet sum to one; the left
    # foot is the tree's root and carries no inertia.
    expected = PAPER_MASS_KG * (1.0 - anth.WINTER['foot'].mass_fraction)
    assert standing.segment_masses().sum() == pytest.approx(expected, rel=1e-12)


def test_upright_geometry_from_drillis_contini_proportions(standing):
    data = standing.data
    pin.framesForwardKinematics(standing.model, data, standing.q_upright)
    h = PAPER_HEIGHT_M
    hip_height = 0.530 * h  # greater trochanter height, Winter Fig. 4.1
    hat_com = data.oMf[standing.hat_com_frame].translation
    assert hat_com[0] == pytest.approx(0.0, abs=1e-12)
    assert hat_com[1] == pytest.approx(0.0, abs=1e-12)
    assert hat_com[2] == pytest.approx(hip_height + 0.626 * 0.288 * h, rel=1e-9)
    foot = standing.foot_reference.translation
    assert foot == pytest.approx([0.0, -0.5 * 0.191 * h, 0.039 * h], abs=1e-9)


def test_paper_order_names_and_index_maps(standing):
    assert [d.paper for d in PAPER_DOFS] == [f'q{i}' for i in range(1, 7)] + \
        [f'p{i}' for i in range(1, 7)]
    assert DOF_NAMES[2] == 'knee_left' and DOF_NAMES[10] == 'hip_right'
    paper = np.arange(12.0)
    assert np.array_equal(standing.paper_vector(standing.tree_vector(paper)), paper)
    values = {name: float(i) for i, name in enumerate(DOF_NAMES)}
    assert np.array_equal(standing.paper_vector(standing.from_mapping(values)), paper)
    with pytest.raises(KeyError, match='missing'):
        standing.from_mapping({'knee_left': 0.0})
    with pytest.raises(KeyError, match='unknown'):
        standing.index('elbow_left')


@pytest.mark.parametrize('bad', [0.0, -1.0, math.nan, math.inf])
def test_bad_body_mass_fails_with_its_name(bad):
    with pytest.raises(ValueError, match='mass_kg'):
        QuietStandingModel(mass_kg=bad)


def test_signs_follow_the_contract(standing):
    def rotations(**angles: float) -> dict:
        values = dict.fromkeys(DOF_NAMES, 0.0)
        values.update(angles)
        return _segment_rotations(standing, standing.from_mapping(values))

    theta = 0.3
    for side in ('left', 'right'):
        r = rotations(**{f'knee_{side}': theta})
        # Knee flexion: the shank's long axis (z, up from the ankle) swings forward relative
        # to the thigh's, i.e. the distal end goes back.
        shank_in_thigh = r[f'thigh_{side}'].T @ r[f'shank_{side}']
        assert (shank_in_thigh @ [0.0, 0.0, -1.0])[0] < 0.0
        r = rotations(**{f'hip_{side}': theta})
        thigh_in_hat = r['hat'].T @ r[f'thigh_{side}']
        assert (thigh_in_hat @ [0.0, 0.0, -1.0])[0] > 0.0  # flexion: the knee goes forward
        r = rotations(**{f'ankle_{side}': theta})
        foot_in_shank = r[f'shank_{side}'].T @ r[f'foot_{side}']
        assert (foot_in_shank @ [1.0, 0.0, 0.0])[2] > 0.0  # dorsiflexion: toes up
        r = rotations(**{f'hip_abduction_{side}': theta})
        thigh_in_hat = r['hat'].T @ r[f'thigh_{side}']
        lateral = 1.0 if side == 'left' else -1.0
        assert lateral * (thigh_in_hat @ [0.0, 0.0, -1.0])[1] > 0.0  # knee moves outwards


def test_both_legs_mean_the_same_anatomical_angles(standing):
    # The same anatomical angles on both legs give mirror-image relative rotations at every
    # joint, although the left leg is crossed foot-to-HAT and the right HAT-to-foot.
    rng = np.random.default_rng(3)
    for _ in range(5):
        per_kind = rng.uniform(-0.4, 0.4, 6)
        values = {}
        for side in ('left', 'right'):
            for kind, value in zip(('ankle_inversion', 'ankle', 'knee', 'hip_abduction', 'hip',
                                    'hip_rotation'), per_kind):
                values[f'{kind}_{side}'] = float(value)
        r = _segment_rotations(standing, standing.from_mapping(values))
        for proximal, distal in (('hat', 'thigh'), ('thigh', 'shank'), ('shank', 'foot')):
            left_prox = r['hat'] if proximal == 'hat' else r[f'{proximal}_left']
            right_prox = r['hat'] if proximal == 'hat' else r[f'{proximal}_right']
            left = left_prox.T @ r[f'{distal}_left']
            right = right_prox.T @ r[f'{distal}_right']
            assert right == pytest.approx(MIRROR @ left @ MIRROR, abs=1e-12)


def test_measured_geometry_overrides_the_proportions():
    from dataclasses import replace
    from fes_plant_sim.quiet_standing.model import geometry_from_height
    wide = replace(geometry_from_height(PAPER_HEIGHT_M), hip_width=0.4)
    standing = QuietStandingModel(geometry=wide)
    assert standing.foot_reference.translation[1] == pytest.approx(-0.2)
    with pytest.raises(ValueError, match='geometry.thigh'):
        QuietStandingModel(geometry=replace(wide, thigh=-0.4))
