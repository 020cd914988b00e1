"""Anthropometric tables: internal consistency of the transcription and the functions' maths."""

import math

from fes_plant_sim import anthropometry as an
import pytest


def test_winter_radii_obey_the_parallel_axis_theorem() -> None:
    # Winter's three radii per row are not independent: r_end^2 = r_com^2 + d_end^2, so a typo
    # in any of the four numbers of a row breaks this. Tolerance 0.01: the book's own rounding
    # leaves up to 0.008 (total leg row), a transcription slip of a digit is larger.
    checked = 0
    for name, row in an.WINTER.items():
        if math.isnan(row.gyration_com):
            continue
        prox = math.sqrt(row.gyration_com ** 2 + row.com_from_proximal ** 2)
        dist = math.sqrt(row.gyration_com ** 2 + (1.0 - row.com_from_proximal) ** 2)
        assert prox == pytest.approx(row.gyration_proximal, abs=0.01), name
        assert dist == pytest.approx(row.gyration_distal, abs=0.01), name
        checked += 1
    assert checked >= 12


def test_winter_composite_masses_add_up() -> None:
    w = {k: v.mass_fraction for k, v in an.WINTER.items()}
    assert w['foot'] + w['shank'] + w['thigh'] == pytest.approx(w['total_leg'])
    assert w['foot'] + w['shank'] == pytest.approx(w['foot_shank'])
    assert w['hand'] + w['forearm'] + w['upper_arm'] == pytest.approx(w['total_arm'])
    assert w['hand'] + w['forearm'] == pytest.approx(w['forearm_hand'])
    assert w['thorax'] + w['abdomen'] + w['pelvis'] == pytest.approx(w['trunk'])
    assert w['head_neck'] + w['trunk'] == pytest.approx(w['trunk_head_neck'])
    assert w['trunk_head_neck'] + 2 * w['total_arm'] == pytest.approx(w['hat'])
    assert w['hat'] + 2 * w['total_leg'] == pytest.approx(1.0)


@pytest.mark.parametrize('sex', an.SEXES)
def test_de_leva_whole_body_mass_is_one(sex: str) -> None:
    t = an.DE_LEVA[sex]
    paired = ('upper_arm', 'forearm', 'hand', 'thigh', 'shank', 'foot')
    total = t['head_neck'].mass_fraction + t['trunk'].mass_fraction + sum(
        2 * t[s].mass_fraction for s in paired)
    assert total == pytest.approx(1.0, abs=0.002)


def test_height_proportions_stack_to_the_height() -> None:
    chain = ('ankle_height', 'shank', 'thigh', 'trunk', 'head_neck')
    assert sum(an.segment_length_from_height(s, 1.78) for s in chain) == pytest.approx(1.78)


def test_functions_scale_as_the_formulas() -> None:
    # Thigh of an 85 kg body, 0.45 m long: m = 0.1 * 85, I = m (0.323 L)^2 (Winter Table 4.1).
    seg = an.winter_segment('thigh', 85.0, 0.45)
    assert seg.mass_kg == pytest.approx(8.5)
    assert seg.com_from_proximal_m == pytest.approx(0.433 * 0.45)
    assert seg.inertia_com_kg_m2 == pytest.approx(8.5 * (0.323 * 0.45) ** 2)
    about_hip = an.segment_inertia('thigh', 85.0, 0.45, about='proximal')
    assert about_hip == pytest.approx(an.parallel_axis(seg.inertia_com_kg_m2, 8.5, 0.433 * 0.45),
                                      rel=0.01)
    ml, ap, ax = an.de_leva_principal_inertia('thigh', 69.0, 0.42, 'male')
    m = 0.1416 * 69.0
    assert (ml, ap, ax) == pytest.approx((m * (0.329 * 0.42) ** 2, m * (0.329 * 0.42) ** 2,
                                          m * (0.149 * 0.42) ** 2))


def test_combine_two_point_masses() -> None:
    # Two 1 kg points at 0 and 2 m: COM at 1 m, inertia 1 + 1 = 2 kg m^2.
    body = an.combine(((1.0, 0.0, 0.0), (1.0, 2.0, 0.0)))
    assert (body.mass_kg, body.com_from_proximal_m, body.inertia_com_kg_m2) == (2.0, 1.0, 2.0)


def test_bad_input_fails_with_a_clear_message() -> None:
    with pytest.raises(KeyError, match='unknown Winter segment'):
        an.segment_mass('tail', 70.0)
    with pytest.raises(ValueError, match='body_mass_kg'):
        an.segment_mass('thigh', -1.0)
    with pytest.raises(ValueError, match='no radius'):
        an.segment_inertia('pelvis', 70.0, 0.2)
    with pytest.raises(KeyError, match='unknown sex'):
        an.de_leva_mass('thigh', 70.0, 'other')
    with pytest.raises(ValueError, match='length_m'):
        an.segment_com('shank', float('nan'))
