"""Patient profiles: every shipped profile loads; bad files fail with the key's name."""

import copy

from fes_plant_sim import patient as pr
import pytest
import yaml

EXPECTED = {'p3_paper000': (1.78, 85.0), 'p1_paper002_female': (1.65, 55.0),
            'p2_paper002_male': (1.75, 69.0), 'subject_paper003': (1.72, 66.7)}


def test_shipped_profiles_load_with_the_papers_numbers() -> None:
    assert set(EXPECTED) <= set(pr.available_profiles())
    for name, (height, mass) in EXPECTED.items():
        profile = pr.load_named(name)
        assert (profile.height_m, profile.mass_kg) == (height, mass)
        assert set(profile.muscles) == set(pr.MUSCLES)


def test_p3_segments_are_paper_000_table_1() -> None:
    seg = pr.load_named('p3_paper000').segments
    # Table 1 shank (floor to knee, 50.7 cm) = ankle height + shank.
    assert seg.ankle_height_m + seg.shank_m == pytest.approx(0.507)
    assert (seg.thigh_m, seg.trunk_m, seg.head_neck_m) == (0.436, 0.513, 0.324)
    assert (seg.upper_arm_m, seg.forearm_m) == (0.335, 0.258)


def _raw() -> dict:
    return yaml.safe_load((pr.profiles_dir() / 'p3_paper000.yaml').read_text())


@pytest.mark.parametrize('mutate, message', [
    (lambda d: d.pop('mass_kg'), 'mass_kg'),
    (lambda d: d['segments'].update(thigh_m=-0.4), 'segments.thigh_m'),
    (lambda d: d['segments'].update(thigh_m=0.6), 'differs from height_m'),
    (lambda d: d['muscles']['quadriceps_left'].update(saturation_pw_us=50.0),
     'muscles.quadriceps_left.saturation_pw_us'),
    (lambda d: d['muscles'].pop('gluteal_right'), "missing muscle 'gluteal_right'"),
    (lambda d: d['muscles'].update(soleus_left={}), 'unknown muscle'),
    (lambda d: d['arm_effort'].update(share_max=1.5), 'arm_effort.share_max'),
    (lambda d: d['spasticity']['left'].update(gain='high'),
     'spasticity.left.gain: expected a number'),
    (lambda d: d['spasticity'].pop('right'), "spasticity: missing side 'right'"),
    (lambda d: d['passive']['knee'].pop('slope_per_rad'), 'passive.knee: missing'),
    (lambda d: d.update(sex='x'), 'sex'),
    (lambda d: d['environment'].update(seat_height_m=float('nan')), 'must be finite'),
])
def test_bad_profiles_name_the_key(mutate, message: str) -> None:
    data = copy.deepcopy(_raw())
    mutate(data)
    with pytest.raises(pr.ProfileError, match=message):
        pr.profile_from_dict(data)


def test_unreadable_and_malformed_files_name_the_file(tmp_path) -> None:
    with pytest.raises(pr.ProfileError, match='cannot read'):
        pr.load_profile(tmp_path / 'absent.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed')
    with pytest.raises(pr.ProfileError, match='bad.yaml: not valid YAML'):
        pr.load_profile(bad)
