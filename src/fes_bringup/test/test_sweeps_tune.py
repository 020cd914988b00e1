"""
The tuning command: paper 002's ranges, a tiny search, its outputs, resuming, the YAML writer.

The tiny searches run in this process (--in-process; the Ray path is test_sweeps_ray.py) with
two trials per candidate and a lenient re-extension tolerance, so some candidates are feasible
and a parameter file is written.
"""

import csv
import math
import os
import pathlib
from typing import List

from fes_bringup.sweeps import parameter_file, search_space, tune
from fes_common.parameter_files import node_parameters
from fes_control.controllers.factory import default_parameter_file, load_config
from fes_control.controllers.factory import read_parameter_files
import pytest

pytestmark = pytest.mark.slow
BASE = read_parameter_files([default_parameter_file()])
# Seeds whose first two trials end seated within about 3 s.
TINY = ['--trials', '2', '--batch', '2', '--seed', '4', '--validation-seed', '2',
        '--re-extension-deg', '90', '--in-process', '--quiet']


def rows(output: pathlib.Path) -> List[dict]:
    with (output / 'candidates.csv').open() as stream:
        return list(csv.DictReader(stream))


def test_the_ranges_are_paper_002s_inside_what_the_controller_accepts() -> None:
    for strategy in search_space.SEARCH_SPACES:
        dimensions = search_space.search_space(strategy)
        for dimension in dimensions:
            spec = search_space.spec_of(dimension)
            assert spec.low <= dimension.low < dimension.high <= spec.high, dimension
            # The parameter file (002's figure values) is a candidate of the search: in range,
            # on the step grid, the same on both legs.
            start = tune.base_params(BASE, dimensions)[dimension.key]
            assert dimension.low <= start <= dimension.high, (dimension, start)
            steps = (start - dimension.low) / dimension.step
            assert steps == pytest.approx(round(steps)), (dimension, start)
    onzoff = {d.key: (d.low, d.high) for d in search_space.search_space('onzoff')}
    assert onzoff['onzoff.max_velocity_deg_s'] == (110.0, 130.0)
    assert onzoff['onzoff.zone_width_deg_s'] == (30.0, 70.0)
    with pytest.raises(ValueError, match='open_loop'):
        search_space.search_space('open_loop')


def test_summary_counts_a_trial_that_never_sat_or_re_extended_as_failed() -> None:
    good = {'seated': 1.0, 'seat_contact_velocity_deg_s': 60.0, 're_extension_deg': 2.0,
            'knee_end_velocity_deg_s': 50.0, 'peak_seat_force_n': 900.0}
    summary = tune.summarise([good, {**good, 'seat_contact_velocity_deg_s': 80.0}], 5.0)
    assert summary['seat_contact_velocity_deg_s'] == 70.0 and summary['violations'] == 0.0
    bounced = {**good, 're_extension_deg': 12.0}
    never = {**good, 'seated': 0.0, 'seat_contact_velocity_deg_s': math.nan}
    summary = tune.summarise([good, bounced, never], 5.0)
    assert summary['violations'] == 2.0 and summary['unseated_trials'] == 1.0
    assert summary['re_extension_excess_deg'] == pytest.approx(7.0)
    assert summary['seat_contact_velocity_deg_s'] == 60.0   # over the trials that touched
    assert math.isinf(tune.summarise([never], 5.0)['seat_contact_velocity_deg_s'])


def test_a_tiny_search_writes_a_parameter_file_the_controllers_load(
        tmp_path: pathlib.Path) -> None:
    output = tmp_path / 'run'
    status = tune.main(['--candidates', '4', '--output', str(output)] + TINY)
    assert status == 0
    table = rows(output)
    assert [int(r['number']) for r in table] == [0, 1, 2, 3]
    keys = [d.key for d in search_space.search_space('onzoff')]
    # Candidate 0 is the parameter file's own values; the others differ, inside the ranges.
    assert {k: float(table[0][k]) for k in keys} == tune.base_params(
        BASE, search_space.search_space('onzoff'))
    assert len({tuple(r[k] for k in keys) for r in table}) == 4
    for dimension in search_space.search_space('onzoff'):
        assert all(dimension.low <= float(r[dimension.key]) <= dimension.high for r in table)
    best = min((r for r in table if r['feasible'] == 'True'),
               key=lambda r: float(r['seat_contact_velocity_deg_s']))
    values = read_parameter_files([output / 'params.yaml'])
    cfg = load_config(values)
    assert cfg.sit_down_strategy == 'onzoff'
    for dimension in search_space.search_space('onzoff'):
        for leg in ('left', 'right'):
            assert cfg.groups[dimension.group][leg][dimension.name] == float(
                best[dimension.key])
    # Every other parameter is the base file's.
    tuned = {key for d in search_space.search_space('onzoff') for key in d.leg_values(0.0)}
    assert {k: v for k, v in values.items() if k not in tuned} == {
        **{k: v for k, v in BASE.items() if k not in tuned}, 'sit_down_strategy': 'onzoff'}
    header = (output / 'params.yaml').read_text().split('/**:')[0]
    assert 'command: ./fes run fes_bringup tune_sit_down --candidates 4' in header
    assert "paper 002's values (fes_control's controllers.yaml), candidate 0" in header
    assert (output / 'sweep.png').stat().st_size > 10_000
    assert (output / 'summary.md').read_text().startswith('# Sit-down tuning of onzoff')


def test_an_onoff_search_runs_and_writes_values_on_the_step_grid(
        tmp_path: pathlib.Path) -> None:
    args = ['--strategy', 'onoff', '--candidates', '3', '--batch', '3', '--output',
            str(tmp_path), '--no-validation'] + TINY[:2] + TINY[4:]
    assert tune.main(args) == 0
    table = rows(tmp_path)
    assert [r['state'] for r in table] == ['COMPLETE'] * 3
    # Proposed on a 0.01 grid, written without float residue (-1.89, not -1.8900000000000001).
    assert all(len(r['onoff.gradient_1_s']) <= len('-1.85') for r in table), table
    assert len({r['onoff.gradient_1_s'] for r in table}) == 3
    text = (tmp_path / 'params.yaml').read_text().split('/**:')[1]
    gradient = float(text.split('gradient_1_s: ')[1].split()[0])
    assert -2.2 <= gradient <= -1.8 and len(repr(gradient)) <= len('-1.85'), gradient
    assert 'sit_down_strategy: "onoff"' in text


def test_a_run_with_no_feasible_candidate_leaves_no_parameter_file(
        tmp_path: pathlib.Path) -> None:
    # An earlier run's file in the same directory, then a new study there that nothing passes:
    # 002's values alone, with no knee re-extension allowed at all.
    (tmp_path / 'params.yaml').write_text('/**:\n  ros__parameters: {}\n')
    strict = ['--candidates', '1', '--re-extension-deg', '0', '--no-validation'] + TINY[:6] + \
        TINY[10:]
    assert tune.main(['--output', str(tmp_path)] + strict) == 1
    assert [r['feasible'] for r in rows(tmp_path)] == ['False']
    assert not (tmp_path / 'params.yaml').exists()
    assert 'fails the constraint' in (tmp_path / 'summary.md').read_text()


def test_a_stopped_search_resumes_to_the_same_result(tmp_path: pathlib.Path) -> None:
    straight, resumed = tmp_path / 'straight', tmp_path / 'resumed'
    quick = TINY + ['--no-validation']
    tune.main(['--candidates', '4', '--output', str(straight)] + quick)
    tune.main(['--candidates', '2', '--output', str(resumed)] + quick)
    assert len(rows(resumed)) == 2
    tune.main(['--candidates', '4', '--output', str(resumed)] + quick)
    assert rows(resumed) == rows(straight)


def test_resuming_with_other_settings_fails_naming_them(tmp_path: pathlib.Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    tune.main(['--candidates', '1', '--output', str(tmp_path), '--no-validation'] + TINY)
    capsys.readouterr()
    other = ['--trials', '3'] + TINY[2:]
    assert tune.main(['--candidates', '2', '--output', str(tmp_path)] + other) == 2
    error = capsys.readouterr().err
    assert error.startswith('tune_sit_down: error: ') and 'other settings (trials)' in error
    assert len(rows(tmp_path)) == 1   # the study it holds is untouched


def test_a_study_begun_on_another_model_is_not_resumed(tmp_path: pathlib.Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    tune.main(['--candidates', '1', '--output', str(tmp_path), '--no-validation'] + TINY)
    # As if the plant, the controllers or the patient file had changed since.
    monkeypatch.setattr(tune, 'model_fingerprint', lambda profiles: 'another model')
    assert tune.main(['--candidates', '2', '--output', str(tmp_path), '--no-validation']
                     + TINY) == 2
    assert len(rows(tmp_path)) == 1


def test_the_model_fingerprint_follows_the_patient() -> None:
    one = tune.model_fingerprint(['p1_paper002_female'])
    assert one == tune.model_fingerprint(['p1_paper002_female'])
    assert one != tune.model_fingerprint(['p2_paper002_male'])


def test_the_yaml_writer_round_trips_the_controllers_file(tmp_path: pathlib.Path) -> None:
    path = parameter_file.write(tmp_path / 'p.yaml', BASE, header=['a comment'],
                                notes={'onzoff.left.ox_low_deg': 'a note'})
    text = path.read_text()
    assert text.startswith('# a comment\n/**:\n  ros__parameters:\n')
    assert 'ox_low_deg: -10.0  # a note' in text
    assert node_parameters(text, 'controller') == BASE
    assert all(isinstance(v, float) for k, v in node_parameters(text, 'controller').items()
               if isinstance(BASE[k], float))
    with pytest.raises(ValueError, match='non-finite'):
        parameter_file.write(tmp_path / 'q.yaml', {'a.b': math.nan})
    with pytest.raises(ValueError, match='also a group'):
        parameter_file.nest({'a.b': 1.0, 'a': 2.0})


def test_identical_tables_compare_bit_for_bit_with_nan_equal_to_nan() -> None:
    from fes_bringup.sweeps.runner import identical
    row = {'a': 1.0, 'b': math.nan}
    assert identical([[row]], [[dict(row)]])
    assert not identical([[row]], [[{**row, 'a': 1.0 + 2 ** -52}]])
    assert not identical([[row]], [[{**row, 'b': 0.0}]])
    assert not identical([[row]], [[row, row]])
    assert not identical([[row]], [[{'a': 1.0}]])


def test_runner_arguments_say_what_is_wrong() -> None:
    import argparse
    from fes_bringup.sweeps import runner
    assert runner.on_loopback('127.0.0.1:6379') and runner.on_loopback('localhost:6379')
    assert runner.on_loopback('[::1]:6379') and runner.on_loopback('127.0.0.2:6379')
    assert not runner.on_loopback('192.0.2.7:6379') and not runner.on_loopback('head:6379')
    with pytest.raises(ValueError, match='at least 1'):
        runner.Runner(workers=0)
    with pytest.raises(ValueError, match='local Ray'):
        runner.Runner(address='head:6379', workers=2)
    parser = argparse.ArgumentParser()
    runner.add_arguments(parser)
    with pytest.raises(ValueError, match='without Ray'):
        runner.from_arguments(parser.parse_args(['--in-process', '--workers', '2']))
    assert isinstance(runner.from_arguments(parser.parse_args(['--in-process'])),
                      runner.InProcessRunner)
    assert runner.from_arguments(parser.parse_args([])).workers == os.cpu_count()


@pytest.mark.parametrize('wrong, named', [
    (['--re-extension-deg', '-1'], '--re-extension-deg'),
    (['--re-extension-deg', 'nan'], '--re-extension-deg'),
    (['--stand-s', '-5'], '--stand-s'),
    (['--stand-s', 'inf'], '--stand-s'),
    (['--validation-trials', '0'], '--validation-trials'),
    (['--workers', '0'], '--workers'),
    (['--in-process', '--workers', '2'], '--in-process'),
    (['--address', 'head:6379', '--workers', '2'], '--workers'),
])
def test_wrong_arguments_are_usage_errors_before_any_trial(
        wrong: List[str], named: str, tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as stopped:
        tune.parse(['--output', str(tmp_path / 'out')] + wrong)
    assert stopped.value.code == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()


def test_the_report_names_the_parameter_files_it_started_from() -> None:
    assert "paper 002's values" in tune.start_label(None)
    assert tune.start_label(['/x/onzoff_p1/params.yaml']) == 'the given parameter file params.yaml'


@pytest.mark.parametrize('wrong', [['--repeats', '0'], ['--trials', '0']])
def test_the_worker_benchmark_refuses_nothing_to_measure(wrong: List[str]) -> None:
    from fes_bringup.sweeps import bench_workers
    with pytest.raises(SystemExit) as stopped:
        bench_workers.main(wrong)
    assert stopped.value.code == 2
