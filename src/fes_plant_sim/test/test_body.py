"""The two-legged sagittal body, its URDF and the planar kinematics of its contact points."""

import xml.etree.ElementTree as ET

from fes_plant_sim import anthropometry as an
from fes_plant_sim import body
from fes_plant_sim import plant as pl
from fes_plant_sim.patient import available_profiles, load_named
import numpy as np
import pinocchio as pin
import pytest


@pytest.mark.parametrize('name', available_profiles())
def test_masses_add_up_to_the_patient(name: str) -> None:
    profile = load_named(name)
    built = body.build_body(profile)
    assert built.total_mass_kg == pytest.approx(profile.mass_kg)
    # One leg per side: each thigh carries Winter's thigh once.
    assert built.thigh.mass_kg == pytest.approx(0.100 * profile.mass_kg)
    assert built.head.mass_kg == pytest.approx(0.081 * profile.mass_kg)
    model = pin.buildModelFromXML(body.to_urdf(built, name))
    assert sum(i.mass for i in model.inertias) == pytest.approx(profile.mass_kg)


def test_urdf_loads_in_pinocchio_with_the_contract_joints() -> None:
    profile = load_named('p3_paper000')
    text = body.to_urdf(body.build_body(profile), profile.name)
    root = ET.fromstring(text)
    names = [j.get('name') for j in root.iter('joint')]
    for side in ('left', 'right'):
        assert [f'obliquity_{side}', f'hip_{side}', f'knee_{side}', f'ankle_{side}'] == \
            [n for n in names if n.endswith(side)]
    model = pin.buildModelFromXML(text)
    assert (model.nq, model.nv) == (12, 12)
    # Standing straight: the knee a thigh below the hip, the ankle a shank below the knee.
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    hip = data.oMi[model.getJointId('hip_left')].translation
    knee = data.oMi[model.getJointId('knee_left')].translation
    ankle = data.oMi[model.getJointId('ankle_left')].translation
    assert hip[2] - knee[2] == pytest.approx(profile.segments.thigh_m)
    assert knee[2] - ankle[2] == pytest.approx(profile.segments.shank_m)
    assert hip[1] == pytest.approx(0.5 * profile.segments.hip_joint_width_m)


def test_upper_body_keeps_the_trunk_and_arms_com_and_inertia() -> None:
    profile = load_named('p3_paper000')
    built = body.build_body(profile)
    m_trunk, m_arms = 0.497 * 85.0, 2 * 0.050 * 85.0
    length = profile.segments.trunk_m
    com = (m_trunk * 0.5 * length + m_arms * length) / (m_trunk + m_arms)
    radius = an.DE_LEVA['male']['trunk'].sagittal * length
    about_hips = m_trunk * radius ** 2 + m_trunk * (0.5 * length) ** 2 + m_arms * length ** 2
    # The pelvis share sits at the hip axis: trunk + pelvis = Winter's trunk and the arms.
    trunk = built.trunk
    assert trunk.mass_kg + built.pelvis_mass_kg == pytest.approx(m_trunk + m_arms)
    assert trunk.mass_kg * trunk.com_z_m == pytest.approx((m_trunk + m_arms) * com)
    assert trunk.inertia_kg_m2 + trunk.mass_kg * trunk.com_z_m ** 2 == pytest.approx(about_hips)
    assert built.pelvis_mass_kg == pytest.approx(0.142 * 85.0)


def test_contact_point_kinematics_equal_pinocchio() -> None:
    plant = pl.Plant(load_named('p1_paper002_female'))
    model = plant.model.copy()
    frames = []
    for link, leg, x, z in plant.contact_points:
        joint = {'thigh': 'hip', 'shank': 'knee', 'foot': 'ankle'}[link]
        side = ('left', 'right')[leg]
        frames.append(model.addFrame(pin.Frame(
            f'point{len(frames)}', model.getJointId(f'{joint}_{side}'), 0,
            pin.SE3(np.eye(3), np.array([x, 0.0, z])), pin.FrameType.OP_FRAME)))
    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.uniform(-1.0, 1.0, 12), rng.uniform(-2.0, 2.0, 12)
        points = plant.chain.evaluate(q, v)
        pin.forwardKinematics(model, data, q, v, np.zeros(12))
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q)
        n = len(frames)
        for k, frame in enumerate(frames):
            world = pin.LOCAL_WORLD_ALIGNED
            expected = (data.oMf[frame].translation, pin.getFrameVelocity(
                model, data, frame, world).linear, pin.getFrameClassicalAcceleration(
                model, data, frame, world).linear, pin.getFrameJacobian(model, data, frame, world))
            for row, axis in ((k, 0), (n + k, 2)):
                assert points.position[row] == pytest.approx(expected[0][axis], abs=1e-12)
                assert points.velocity[row] == pytest.approx(expected[1][axis], abs=1e-12)
                assert points.drift[row] == pytest.approx(expected[2][axis], abs=1e-11)
                assert points.jacobian[row] == pytest.approx(expected[3][axis], abs=1e-12)


def test_command_prints_the_urdf(capsys: pytest.CaptureFixture) -> None:
    assert body.main(['subject_paper003']) == 0
    assert ET.fromstring(capsys.readouterr().out).get('name') == 'subject_paper003'
