"""Tests of the Table I reproduction: the rank of the passive Jacobian over 28 active sets."""

from fes_plant_sim.quiet_standing import nakamura, table1
from fes_plant_sim.quiet_standing.closed_chain import ClosedChain
from fes_plant_sim.quiet_standing.model import QuietStandingModel
import numpy as np
import pytest

A_P_KINDS = ('ankle', 'knee', 'hip')


@pytest.fixture(scope='module')
def reproduction():
    chain = ClosedChain(QuietStandingModel())
    results, runs = table1.reproduce(chain)
    return chain, results, runs


def _passive_pair(active):
    return sorted(set(table1.COLUMN_NAMES) - set(active))


def _kind(name: str) -> str:
    return name.rsplit('_', 1)[0]


def test_there_are_28_candidate_sets():
    sets = table1.candidate_sets()
    assert len(sets) == 28 and len(set(map(frozenset, sets))) == 28
    assert all(not set(s) & set(table1.ALWAYS_PASSIVE) for s in sets)


def test_the_perturbations_move_the_body_and_keep_the_feet(reproduction):
    _, _, runs = reproduction
    assert set(runs) == {'A/P', 'M/L', 'D/L'}
    for run in runs.values():
        assert np.degrees(np.abs(run.q)).max() > 3.0
        assert run.foot_position_error_m.max() < 1e-6


def test_every_case_of_the_paper_is_full_rank(reproduction):
    _, results, _ = reproduction
    full = {frozenset(r.active) for r in results if r.full_rank}
    for case, active in table1.PAPER_TABLE_I.items():
        assert frozenset(active) in full, f'paper case {case}'


def test_full_rank_exactly_when_one_hip_abductor_and_one_sagittal_dof_are_passive(reproduction):
    # Screw argument at upright: the four always-passive axes give roll and yaw only; pitch
    # needs one passive A/P DOF, lateral translation a second roll axis at hip height (one
    # passive hip A/A). Two passive A/P DOF or two passive hip A/A lose one direction.
    _, results, _ = reproduction
    for result in results:
        kinds = sorted(_kind(n) for n in _passive_pair(result.active))
        expected = kinds.count('hip_abduction') == 1 and \
            sum(k in A_P_KINDS for k in kinds) == 1
        assert result.full_rank == expected, result.active
        if not expected:
            assert result.upright_rank == 5
    assert sum(r.full_rank for r in results) == 12


def test_the_table_is_mirror_symmetric(reproduction):
    # A bilaterally symmetric model: a set and its left-right mirror have the same rank.
    _, results, _ = reproduction
    by_set = {frozenset(r.active): r.full_rank for r in results}
    for active, full in by_set.items():
        assert by_set[frozenset(table1.mirror(active))] == full
    assert table1.mirror(('knee_left', 'hip_abduction_right')) == \
        ('knee_right', 'hip_abduction_left')


def test_the_sets_the_paper_does_not_list_are_the_mirrors_of_its_cases(reproduction):
    _, results, _ = reproduction
    full = {frozenset(r.active) for r in results if r.full_rank}
    paper = {frozenset(v) for v in table1.PAPER_TABLE_I.values()}
    assert full - paper == {frozenset(table1.mirror(v)) for v in paper}
    lines = table1.format_table(results).splitlines()
    assert sorted(line.split()[1] for line in lines[9:15]) == sorted(table1.PAPER_TABLE_I)


def test_rank_deficient_set_is_reported_singular(reproduction):
    chain, _, runs = reproduction
    sagittal_only = ('ankle_left', 'ankle_right', 'knee_left', 'knee_right', 'hip_left',
                     'hip_right')  # both hip A/A passive: nothing can hold the pelvis roll
    result = table1.analyse(chain, sagittal_only, runs)
    assert not result.full_rank
    assert result.upright_rank == 5
    with pytest.raises(nakamura.SingularPassiveJacobian, match='singular'):
        nakamura.w_matrix(chain, chain.standing.q_upright, nakamura.split(chain, sagittal_only))
    rows = table1.format_table([result]).splitlines()
    assert rows[3].startswith('-- 0 full-rank sets') and rows[4].startswith('singular')


def test_rank_threshold_separates_the_two_groups_widely(reproduction):
    _, results, _ = reproduction
    full = min(min(r.min_ratio.values()) for r in results if r.full_rank)
    deficient = max(max(r.min_ratio.values()) for r in results if not r.full_rank)
    assert deficient < nakamura.RANK_RTOL / 100.0 < nakamura.RANK_RTOL * 10.0 < full


def test_printed_table_lists_the_paper_cases_first(reproduction):
    _, results, _ = reproduction
    lines = table1.format_table(results).splitlines()
    assert [line.split()[1] for line in lines[3:9]] == list(table1.PAPER_TABLE_I)
    assert 'paper cases not reproduced as full rank: none' in lines[-1]


@pytest.mark.parametrize('active, message', [
    (('ankle_left',) * 6, 'repeated'),
    (('ankle_left', 'knee_left'), 'exactly six'),
    (('ankle_left', 'knee_left', 'hip_left', 'ankle_right', 'knee_right', 'elbow'), 'unknown'),
])
def test_bad_active_sets_are_rejected(reproduction, active, message):
    chain, _, _ = reproduction
    with pytest.raises((ValueError, KeyError), match=message):
        nakamura.split(chain, active)
