"""
Tune a sit-down strategy in simulation: search paper 002's ranges, write a parameter file.

``./fes run fes_bringup tune_sit_down --strategy onzoff --profile p1_paper002_female --output
DIR`` proposes parameter sets (candidates) inside the ranges paper 002 suggests
(fes_bringup.sweeps.search_space) and runs each on the same ``--trials`` simulated sit-downs of
the patient (arm share, arm reaction, spasticity and muscle strengths drawn from ``--seed``, as
in paper 002's experiment; ``--nominal``: one trial in the profile's nominal conditions).
Objective: the mean knee angular velocity at seat contact (the faster knee; infinite if no trial
touched the seat), minimised subject to every trial ending seated with no knee re-extension
above ``--re-extension-deg`` (fes_bringup.sweeps.outcomes). The first candidate is the parameter
file's own values (002's Fig. 7 in config/controllers/controllers.yaml), so the result is
compared with them on the same trials, and again on other trials (``--validation-seed``,
``--validation-trials``: a population drawn from the profile, also after ``--nominal``).

The search is Optuna's TPE sampler with constraints (``Trial.set_constraint``): it
proposes ``--batch`` candidates at a time from what is known, Ray runs their trials, and the
next batch starts when the whole batch is told. Each proposal's random state is derived from
the seed and the candidate's number, so the search is the same on 1 or 2 workers or a cluster,
and a run that was stopped resumes from its journal where it stopped (the same command again).

Written to ``--output``: ``study.journal`` (Optuna's journal: resume), ``candidates.csv`` (every
candidate so far, rewritten as each one finishes: watch it), ``params.yaml`` (ros__parameters
of the best feasible candidate, every controller parameter, for ``--params-file``),
``sweep.png`` (the outcome against each parameter) and ``summary.md``.
"""

import argparse
import csv
from dataclasses import dataclass
import datetime
import hashlib
import math
import pathlib
import shlex
import sys
import textwrap
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from fes_bringup import experiment
from fes_bringup.experiment import make_session
from fes_bringup.sweeps import outcomes, parameter_file, runner as trial_runner
from fes_bringup.sweeps.figure import plot_sweep
from fes_bringup.sweeps.search_space import default_of, Dimension, on_grid, search_space
from fes_common.host import describe_machine
import fes_control
from fes_control.controllers.factory import default_parameter_file, read_parameter_files
from fes_control.controllers.params import ControllerConfigError
from fes_control.supervisor.session_controller import SessionController
import fes_plant_sim
from fes_plant_sim import batch
from fes_plant_sim.patient import load_named, Profile
from fes_recording.session_info import software_identity
import numpy as np
import optuna

OBJECTIVE = 'seat_contact_velocity_deg_s'
OBJECTIVE_TEXT = 'mean knee angular velocity at seat contact (faster knee), deg/s'
STUDY_NAME = 'sit_down_tuning'
# Random candidates before TPE models the results (Optuna's default is 10; six dimensions).
STARTUP_CANDIDATES = 16
COMMAND = './fes run fes_bringup tune_sit_down'
# Trials that did not end seated, and the re-extension beyond the tolerance summed over trials.
CONSTRAINTS = ('unseated_trials', 're_extension_excess_deg')


@dataclass(frozen=True)
class SitDownSession:
    """Build paper 002's session controller (standing, then sitting down) for a trial."""

    values: Tuple[Tuple[str, Any], ...]
    strategy: str
    stand_s: float

    def __call__(self, profile: Profile) -> SessionController:
        """Return a fresh session controller (the profile does not change the controller)."""
        return make_session(dict(self.values), self.strategy, self.stand_s)


@dataclass(frozen=True)
class Settings:
    """What defines a tuning run: a resumed run must have the same."""

    strategy: str
    profiles: Tuple[str, ...]
    trials: int
    seed: int
    nominal: bool
    stand_s: float
    re_extension_deg: float
    base: Tuple[Tuple[str, Any], ...]

    def trial_set(self, values: Mapping[str, Any]) -> trial_runner.TrialSet:
        """Return the trials of one candidate: the same trials for every candidate."""
        return trial_runner.TrialSet(self.session(values), outcomes.sit_down_outcomes,
                                     self.trials, self.seed, self.profiles,
                                     vary=not self.nominal)

    def other_trials(self, values: Mapping[str, Any], seed: int,
                     count: int) -> trial_runner.TrialSet:
        """Return ``count`` trials drawn from ``seed`` (a population, also after --nominal)."""
        return trial_runner.TrialSet(self.session(values), outcomes.sit_down_outcomes, count,
                                     seed, self.profiles)

    def session(self, values: Mapping[str, Any]) -> SitDownSession:
        """Return the controller factory of a candidate's parameters."""
        return SitDownSession(tuple(sorted(values.items())), self.strategy, self.stand_s)

    def attrs(self, dimensions: Sequence[Dimension]) -> Dict[str, Any]:
        """Return the settings as JSON values (kept in the study, compared on resume)."""
        return {'model': model_fingerprint(self.profiles),
                'strategy': self.strategy, 'profiles': list(self.profiles),
                'trials': self.trials, 'seed': self.seed, 'nominal': self.nominal,
                'stand_s': self.stand_s, 're_extension_deg': self.re_extension_deg,
                'base': dict(self.base),
                'space': [[d.key, d.low, d.high, d.step] for d in dimensions]}


def model_fingerprint(profiles: Sequence[str]) -> str:
    """
    Return a digest of what decides a trial's outcome besides the parameters.

    The plant and controller code, the session and outcome measures of a trial, and the
    patients: a study is resumed only on the model it began with.
    """
    digest = hashlib.sha256()
    files = [path for package in (fes_plant_sim, fes_control)
             for path in sorted(pathlib.Path(package.__file__).parent.rglob('*.py'))]
    files += [pathlib.Path(module.__file__) for module in (outcomes, experiment)]
    for path in files:
        digest.update(path.name.encode() + path.read_bytes())
    for name in profiles:
        digest.update(repr(load_named(name)).encode())
    return digest.hexdigest()[:16]


def candidate_values(base: Mapping[str, Any], dimensions: Sequence[Dimension],
                     params: Mapping[str, float]) -> Dict[str, Any]:
    """Return the flat controller parameters of a candidate: the base with its values."""
    values = dict(base)
    for dimension in dimensions:
        values.update(dimension.leg_values(params[dimension.key]))
    return values


def summarise(rows: Sequence[Mapping[str, float]], re_extension_deg: float) -> Dict[str, float]:
    """
    Return a candidate's summary over its trials.

    A trial fails if it did not end seated or a knee re-extended by more than
    ``re_extension_deg``; ``violations`` counts them (the constraint: 0).
    """
    contact = np.array([row[OBJECTIVE] for row in rows])
    touched = contact[np.isfinite(contact)]
    excess = [max(0.0, row['re_extension_deg'] - re_extension_deg) for row in rows]
    unseated = [row['seated'] < 1.0 for row in rows]
    failed = [u or e > 0.0 for u, e in zip(unseated, excess)]
    end = np.array([row['knee_end_velocity_deg_s'] for row in rows])
    return {
        OBJECTIVE: float(touched.mean()) if touched.size else math.inf,
        'sd_deg_s': float(touched.std(ddof=1)) if touched.size > 1 else 0.0,
        'worst_deg_s': float(touched.max()) if touched.size else math.inf,
        'violations': float(sum(failed)),
        'unseated_trials': float(sum(unseated)),
        're_extension_excess_deg': float(sum(excess)),
        'seated': float(sum(row['seated'] for row in rows)),
        'max_re_extension_deg': float(max(row['re_extension_deg'] for row in rows)),
        'knee_end_velocity_deg_s': float(np.nanmean(end)) if np.isfinite(end).any()
        else math.nan,
        'peak_seat_force_n': float(np.mean([row['peak_seat_force_n'] for row in rows])),
    }


def sampler_for(seed: int, number: int) -> optuna.samplers.TPESampler:
    """Return the sampler that proposes candidate ``number``: its random state from both."""
    state = int(np.random.SeedSequence([seed, number]).generate_state(1)[0])
    return optuna.samplers.TPESampler(seed=state, n_startup_trials=STARTUP_CANDIDATES,
                                      multivariate=True, constant_liar=True)


class SettingsMismatch(ValueError):
    """A resumed study was made with other settings."""


def open_study(output: pathlib.Path, settings: Settings,
               dimensions: Sequence[Dimension]) -> optuna.Study:
    """Open (or create) the study journal in ``output``; a new one starts with the baseline."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    backend = optuna.storages.journal.JournalFileBackend(str(output / 'study.journal'))
    study = optuna.create_study(storage=optuna.storages.journal.JournalStorage(backend),
                                study_name=STUDY_NAME, direction='minimize',
                                load_if_exists=True)
    wanted = settings.attrs(dimensions)
    if not study.user_attrs:
        for key, value in wanted.items():
            study.set_user_attr(key, value)
    differing = sorted(k for k in wanted if study.user_attrs.get(k) != wanted[k])
    if differing:
        raise SettingsMismatch(
            f'{output} holds a study with other settings ({", ".join(differing)}): give '
            'another --output, or the same arguments to resume it')
    if not study.trials:
        study.enqueue_trial(base_params(dict(settings.base), dimensions),
                            user_attrs={'baseline': True})
    return study


def base_params(base: Mapping[str, Any], dimensions: Sequence[Dimension]) -> Dict[str, float]:
    """Return the parameter file's values of the searched parameters (the same on both legs)."""
    params = {}
    for dimension in dimensions:
        values = {base.get(key, default_of(dimension)) for key in dimension.leg_values(0.0)}
        if len(values) != 1:
            raise ValueError(f'the parameter file sets {dimension.key} differently per leg; '
                             'the search sets both legs alike, so it starts from one value')
        params[dimension.key] = float(values.pop())
    return params


def propose(study: optuna.Study, seed: int, dimensions: Sequence[Dimension],
            count: int) -> None:
    """Ask ``count`` new candidates (they stay RUNNING until told)."""
    for _ in range(count):
        study.sampler = sampler_for(seed, len(study.trials))
        trial = study.ask()
        for dimension in dimensions:
            trial.suggest_float(dimension.key, dimension.low, dimension.high,
                                step=dimension.step)


def unfinished(study: optuna.Study) -> List[optuna.trial.FrozenTrial]:
    """Return the proposed candidates not yet told, by number."""
    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))


def evaluate(study: optuna.Study, settings: Settings, dimensions: Sequence[Dimension],
             runner: Any, output: pathlib.Path, progress: bool) -> None:
    """Run the trials of every unfinished candidate and tell each as its trials complete."""
    pending = unfinished(study)
    sets: List[trial_runner.TrialSet] = []
    running: List[optuna.trial.FrozenTrial] = []
    for frozen in pending:
        values = candidate_values(dict(settings.base), dimensions, frozen.params)
        handle = optuna.trial.Trial(study, frozen._trial_id)  # a told-later trial, by its id
        try:
            settings.session(values)(None)
        except ControllerConfigError as error:
            handle.set_user_attr('error', str(error))
            study.tell(handle, state=optuna.trial.TrialState.FAIL)
            continue
        sets.append(settings.trial_set(values))
        running.append(frozen)
    if not sets:
        write_interim(study, dimensions, output)
        return
    first, last = running[0].number, running[-1].number
    bar = batch.Progress(len(sets) * settings.trials,
                         f'candidates {first}-{last}') if progress else None
    rows: List[List[Optional[Dict[str, float]]]] = [[None] * s.count for s in sets]
    left = [s.count for s in sets]
    for done, ((position, index), result) in enumerate(runner.results(sets), 1):
        rows[position][index] = result.outcomes
        left[position] -= 1
        if left[position] == 0:
            summary = summarise(rows[position], settings.re_extension_deg)
            handle = optuna.trial.Trial(study, running[position]._trial_id)
            for key, value in summary.items():
                handle.set_user_attr(key, value)
            # The constraints the sampler reads (feasible when both are 0); it ranks the
            # infeasible candidates by their sum, so the re-extension excess guides it.
            for key in CONSTRAINTS:
                handle.set_constraint(key, summary[key])
            study.tell(handle, summary[OBJECTIVE])
            write_interim(study, dimensions, output)
        if bar is not None:
            bar.update(done)


def feasible(trial: optuna.trial.FrozenTrial) -> bool:
    """Return whether a told candidate met the constraint (every trial seated, no re-ext.)."""
    return trial.state == optuna.trial.TrialState.COMPLETE and \
        trial.user_attrs.get('violations') == 0.0


def best_feasible(study: optuna.Study) -> Optional[optuna.trial.FrozenTrial]:
    """Return the feasible candidate with the lowest objective (the lowest number on ties)."""
    candidates = [t for t in study.get_trials(deepcopy=False) if feasible(t)]
    return min(candidates, key=lambda t: (t.value, t.number)) if candidates else None


def baseline_trial(study: optuna.Study) -> Optional[optuna.trial.FrozenTrial]:
    """Return the candidate with the parameter file's own values."""
    return next((t for t in study.get_trials(deepcopy=False)
                 if t.user_attrs.get('baseline') and t.state.is_finished()), None)


SUMMARY_COLUMNS = (OBJECTIVE, 'sd_deg_s', 'worst_deg_s', 'violations', 'seated',
                   'unseated_trials', 'max_re_extension_deg', 're_extension_excess_deg',
                   'knee_end_velocity_deg_s', 'peak_seat_force_n')


def table_rows(study: optuna.Study, dimensions: Sequence[Dimension]) -> List[Dict[str, Any]]:
    """Return one row per candidate: number, state, feasible, summary, parameters, error."""
    rows = []
    for trial in study.get_trials(deepcopy=False):
        row: Dict[str, Any] = {'number': trial.number, 'state': trial.state.name,
                               'feasible': feasible(trial)}
        row.update({key: trial.user_attrs.get(key, math.nan) for key in SUMMARY_COLUMNS})
        row.update({d.key: on_grid(trial.params[d.key]) if d.key in trial.params else math.nan
                    for d in dimensions})
        row['error'] = trial.user_attrs.get('error', '')
        rows.append(row)
    return rows


def write_interim(study: optuna.Study, dimensions: Sequence[Dimension],
                  output: pathlib.Path) -> None:
    """Rewrite candidates.csv (through a temporary file, so a reader never sees half)."""
    rows = table_rows(study, dimensions)
    path = output / 'candidates.csv'
    partial = path.with_suffix('.csv.partial')
    with partial.open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]) if rows else ['number'])
        writer.writeheader()
        writer.writerows(rows)
    partial.replace(path)


def describe(summary: Mapping[str, float], trials: int) -> str:
    """Return one line: the objective's mean +- SD, worst, seated and re-extension."""
    return (f'{summary[OBJECTIVE]:.1f} +- {summary["sd_deg_s"]:.1f} deg/s (worst '
            f'{summary["worst_deg_s"]:.1f}), seated {summary["seated"]:.0f}/{trials}, largest '
            f're-extension {summary["max_re_extension_deg"]:.1f} deg, knee end velocity '
            f'{summary["knee_end_velocity_deg_s"]:.1f} deg/s, peak seat force '
            f'{summary["peak_seat_force_n"]:.0f} N')


def validate(settings: Settings, dimensions: Sequence[Dimension],
             chosen: Mapping[str, Mapping[str, float]], seed: int, count: int, runner: Any,
             progress: bool) -> Dict[str, Dict[str, float]]:
    """Return the summary of each named parameter set on ``count`` trials of ``seed``."""
    names = list(chosen)
    sets = [settings.other_trials(candidate_values(dict(settings.base), dimensions, chosen[n]),
                                  seed, count) for n in names]
    bar = batch.Progress(len(sets) * count, f'validation (seed {seed})') if progress else None
    table = runner.run(sets, bar)
    return {name: summarise(rows, settings.re_extension_deg) for name, rows in zip(names, table)}


def report_lines(study: optuna.Study, settings: Settings, dimensions: Sequence[Dimension],
                 argv: Sequence[str], where: str,
                 validation: Mapping[str, Mapping[str, float]], validation_seed: int,
                 validation_trials: int, identity: Mapping[str, str],
                 start: str = "paper 002's values") -> List[str]:
    """
    Return the self-describing report (the summary and the parameter file's header).

    ``identity``: the software's git revision as the run started (fes_recording.session_info);
    ``start``: what the parameter files the search started from are (the baseline's label).
    """
    best, baseline = best_feasible(study), baseline_trial(study)
    told = [t for t in study.get_trials(deepcopy=False) if t.state.is_finished()]
    population = ('the nominal conditions of' if settings.nominal else
                  f'{settings.trials} trials drawn from seed {settings.seed} (arm share, arm '
                  'reaction, spasticity, strengths) of')
    lines = [
        f'Sit-down tuning of {settings.strategy}: {population} {", ".join(settings.profiles)}',
        f'command: {COMMAND} {shlex.join(argv)}',
        f'written {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC; git '
        f'{identity["git_revision"][:12]} (uncommitted changes: {identity["git_dirty"]}); '
        f'trials ran on {where}',
        f'machine: {describe_machine()}',
        f'search: Optuna {optuna.__version__} TPE with constraints, {len(told)} candidates '
        "in 002's ranges: " + ', '.join(f'{d.key} {d.low:g}..{d.high:g}' for d in dimensions),
        f'objective: {OBJECTIVE_TEXT}; constraint: every trial seated with knee re-extension '
        f'<= {settings.re_extension_deg:g} deg',
    ]
    for name, trial in ((start, baseline), ('tuned', best)):
        if trial is None:
            lines.append(f'{name}: no feasible candidate' if name == 'tuned' else
                         f'{name}: not evaluated')
            continue
        lines.append(f'{name}, candidate {trial.number}: '
                     + ', '.join(f'{d.key} {on_grid(trial.params[d.key]):g}'
                                 for d in dimensions))
        lines.append(f'  same trials: {describe(trial.user_attrs, settings.trials)}'
                     + ('' if feasible(trial) else ' (fails the constraint)'))
        label = 'baseline' if trial is baseline else 'tuned'
        if label in validation:
            lines.append(f'  {validation_trials} other trials (seed {validation_seed}): '
                         f'{describe(validation[label], validation_trials)}')
    return lines


def write_outputs(study: optuna.Study, settings: Settings, dimensions: Sequence[Dimension],
                  output: pathlib.Path, lines: Sequence[str]) -> None:
    """Write the figure, the summary and (with a feasible candidate) the parameter file."""
    best, baseline = best_feasible(study), baseline_trial(study)
    rows = table_rows(study, dimensions)
    plot_sweep(rows, [d.key for d in dimensions], OBJECTIVE, output / 'sweep.png',
               '\n'.join(textwrap.fill(line, 150) for line in (lines[0], lines[5])),
               baseline.number if baseline else None,
               best.number if best else None, ylabel='knee velocity at seat contact, deg/s',
               re_extension_deg=settings.re_extension_deg)
    (output / 'summary.md').write_text('\n'.join(['# ' + lines[0], ''] + [
        f'- {line.strip()}' for line in lines[1:]]) + '\n')
    if best is None:
        # A file left by an earlier run in this directory must not look like this run's result.
        (output / 'params.yaml').unlink(missing_ok=True)
        return
    values = candidate_values(dict(settings.base), dimensions, best.params)
    values['sit_down_strategy'] = settings.strategy
    base = dict(settings.base)
    notes = {key: f'tuned (file given: {base.get(key)})'
             for d in dimensions for key in d.leg_values(0.0)}
    header = list(lines) + ['', f'Load: ./fes run fes_control controller --ros-args '
                            f'--params-file {output / "params.yaml"}']
    parameter_file.write(output / 'params.yaml', values, header, notes)


def parse(argv: Optional[Sequence[str]]) -> argparse.Namespace:
    """Parse the command line."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--strategy', default='onzoff', help="'onzoff' or 'onoff'")
    parser.add_argument('--profile', nargs='+', default=['p1_paper002_female'],
                        help='patient profiles (config/patients), used in turn by the trials')
    parser.add_argument('--trials', type=int, default=20, help='trials per candidate')
    parser.add_argument('--seed', type=int, default=0, help='seed of the trials')
    parser.add_argument('--nominal', action='store_true',
                        help="one trial in the profile's nominal conditions, not a population")
    parser.add_argument('--candidates', type=int, default=64,
                        help='parameter sets to try in all (a resumed run adds up to this)')
    parser.add_argument('--batch', type=int, default=8,
                        help='candidates proposed together (part of the search: not the '
                        'worker count)')
    parser.add_argument('--re-extension-deg', type=float, default=5.0,
                        help='largest knee re-extension a trial may show, deg')
    parser.add_argument('--validation-seed', type=int, default=None,
                        help='seed of the other trials that check the result, drawn as a '
                        'population also after --nominal (default: seed + 1)')
    parser.add_argument('--validation-trials', type=int, default=None,
                        help='how many other trials (default: --trials; 20 after --nominal)')
    parser.add_argument('--no-validation', action='store_true',
                        help='skip the check on other trials')
    parser.add_argument('--stand-s', type=float, default=1.0,
                        help='standing time before sitting down is requested, s')
    parser.add_argument('--params-file', action='append', default=None,
                        help='controller parameter YAML to start from (default: '
                        "fes_control's controllers.yaml, 002's values); repeatable")
    parser.add_argument('--output', type=pathlib.Path, required=True,
                        help='directory of the journal, candidates.csv, params.yaml, sweep.png')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    trial_runner.add_arguments(parser)
    args = parser.parse_args(argv)
    trial_runner.check_arguments(parser, args)
    if args.trials < 1 or args.candidates < 1 or args.batch < 1:
        parser.error('--trials, --candidates and --batch must be at least 1')
    if not math.isfinite(args.re_extension_deg) or args.re_extension_deg < 0.0:
        parser.error(f'--re-extension-deg must be a finite angle of at least 0, got '
                     f'{args.re_extension_deg}')
    if not math.isfinite(args.stand_s) or args.stand_s <= 0.0:
        parser.error(f'--stand-s must be a finite time above 0, got {args.stand_s}')
    if args.validation_trials is not None and args.validation_trials < 1:
        parser.error(f'--validation-trials must be at least 1 (or give --no-validation), got '
                     f'{args.validation_trials}')
    if args.validation_trials is None:
        args.validation_trials = 20 if args.nominal else args.trials
    if args.validation_seed is None:
        args.validation_seed = args.seed + 1
    if args.nominal:
        args.trials = 1
    return args


def start_label(params_files: Optional[Sequence[str]]) -> str:
    """Name the starting parameter set in the report: 002's values, or the files given."""
    if not params_files:
        return "paper 002's values (fes_control's controllers.yaml)"
    return 'the given parameter file' + ('s ' if len(params_files) > 1 else ' ') + \
        ', '.join(pathlib.Path(name).name for name in params_files)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run (or resume) the search, then write the outputs and print the report."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parse(argv)
    dimensions = search_space(args.strategy)
    base = read_parameter_files(args.params_file or [default_parameter_file()])
    settings = Settings(args.strategy, tuple(args.profile), args.trials, args.seed,
                        args.nominal, args.stand_s, args.re_extension_deg,
                        tuple(sorted(base.items())))
    args.output.mkdir(parents=True, exist_ok=True)
    identity = software_identity()
    try:
        study = open_study(args.output, settings, dimensions)
    except SettingsMismatch as mismatch:
        print(f'tune_sit_down: error: {mismatch}', file=sys.stderr)
        return 2
    progress = not args.quiet
    with trial_runner.from_arguments(args) as runner:
        while True:
            evaluate(study, settings, dimensions, runner, args.output, progress)
            remaining = args.candidates - len(study.get_trials(deepcopy=False, states=(
                optuna.trial.TrialState.RUNNING, optuna.trial.TrialState.COMPLETE,
                optuna.trial.TrialState.FAIL)))
            if remaining <= 0:
                break
            propose(study, args.seed, dimensions, min(args.batch, remaining))
            best = best_feasible(study)
            if progress and best is not None:
                print(f'best so far: candidate {best.number}, {best.value:.1f} deg/s',
                      file=sys.stderr)
        best, baseline = best_feasible(study), baseline_trial(study)
        chosen = {'baseline': baseline.params} if baseline is not None else {}
        if best is not None:
            chosen['tuned'] = best.params
        validation = validate(settings, dimensions, chosen, args.validation_seed,
                              args.validation_trials, runner, progress) \
            if not args.no_validation else {}
        lines = report_lines(study, settings, dimensions, argv, runner.description,
                             validation, args.validation_seed, args.validation_trials,
                             identity, start_label(args.params_file))
    write_outputs(study, settings, dimensions, args.output, lines)
    print('\n'.join(lines))
    written = ['params.yaml'] if best is not None else []
    print(f'written in {args.output}: ' + ', '.join(written + ['sweep.png', 'candidates.csv',
                                                               'summary.md']))
    return 0 if best is not None else 1


if __name__ == '__main__':
    sys.exit(main())
