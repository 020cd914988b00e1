"""The lumped sagittal body and its URDF."""

import xml.etree.ElementTree as ET

from fes_plant_sim import anthropometry as an
from fes_plant_sim import body
from fes_plant_sim.patient import available_profiles, load_named
import pinocchio as pin
import pytest


@pytest.mark.parametrize('name', available_profiles())
def test_masses_add_up_to_the_patient(name: str) -> None:
    profile = load_named(name)
    lumped = body.build_body(profile)
    assert lumped.total_mass_kg == pytest.approx(profile.mass_kg)
    # Both legs lumped: the thigh link carries twice Winter's thigh.
    assert lumped.link('thigh').mass_kg == pytest.approx(2 * 0.100 * profile.mass_kg)
    assert lumped.link('head').mass_kg == pytest.approx(0.081 * profile.mass_kg)


def test_urdf_parses_as_xml_and_loads_in_pinocchio() -> None:
    profile = load_named('p3_paper000')
    lumped = body.build_body(profile)
    text = body.to_urdf(lumped, profile.name)
    root = ET.fromstring(text)
    masses = [float(m.get('value')) for m in root.iter('mass')]
    assert sum(masses) == pytest.approx(profile.mass_kg)
    assert [j.get('name') for j in root.iter('joint')] == list(body.JOINTS)
    model = pin.buildModelFromXML(text)
    assert (model.nq, model.nv) == (4, 4)
    # The knee sits a shank length above the ankle, the hip a thigh above the knee.
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    knee = data.oMi[model.getJointId('knee')].translation
    hip = data.oMi[model.getJointId('hip')].translation
    assert knee[2] == pytest.approx(profile.segments.ankle_height_m + profile.segments.shank_m)
    assert hip[2] - knee[2] == pytest.approx(profile.segments.thigh_m)


def test_trunk_com_combines_trunk_and_arms() -> None:
    profile = load_named('p3_paper000')
    trunk = body.build_body(profile).link('trunk')
    m_trunk, m_arms = 0.497 * 85.0, 2 * 0.050 * 85.0
    length = profile.segments.trunk_m
    expected = (m_trunk * 0.5 * length + m_arms * length) / (m_trunk + m_arms)
    assert trunk.com_m == pytest.approx(expected)
    radius = an.DE_LEVA['male']['trunk'].sagittal * length
    assert trunk.inertia_kg_m2 == pytest.approx(
        m_trunk * radius ** 2 + m_trunk * (0.5 * length - expected) ** 2 +
        m_arms * (length - expected) ** 2)


def test_command_prints_the_urdf(capsys: pytest.CaptureFixture) -> None:
    assert body.main(['subject_paper003']) == 0
    assert ET.fromstring(capsys.readouterr().out).get('name') == 'subject_paper003'
