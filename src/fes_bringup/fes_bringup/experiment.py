"""
Paper 002's experiment in simulation: knee end velocity of the three sitting-down controllers.

``python -m fes_bringup.experiment [--trials 30] [--seed 0]`` runs the same ``--trials``
simulated sit-down trials (fes_plant_sim.batch.sit_down_trials: 002's two patients in turn, with
the arm share, arm reaction, spasticity and muscle strengths of each trial drawn from the seed;
``--profiles`` changes them) with each controller: open loop, On/Off, ONZOFF. Every trial starts
standing under the standing controller, sitting down is requested after ``--stand-s`` and the
supervisor moves through BUCKLE1, BUCKLE2 and SIT_DOWN on the knee angles
(fes_control.supervisor.session_controller). The knee end velocity is the knee angular
velocity as SIT_DOWN is entered, at the same knee angle for every controller
(sit_down.<leg>.seat_knee_deg, reached by both knees), as 002 III.C measures it for ONZOFF;
left side, as in 002's figures. Beside it, where the outcome matters: the knee angular velocity
as the seat starts carrying weight (the faster knee) and the peak seat force
(fes_bringup.sweeps.outcomes). Printed: mean and SD per controller,
the Wilcoxon rank-sum p-value of ONZOFF against On/Off, and 002's figures beside them
(67.6 +- 33.1 against 106.9 +- 16.7 deg/s, p = 0.0002).

``--sensitivity`` then reruns the same trials with one parameter of On/Off or ONZOFF at an end
of the range 002 suggests (both legs), and gives each setting's change of the knee end velocity
against the nominal setting with the paired Wilcoxon signed-rank p-value (same patients, same
conditions): whether the simulator can rank the settings.

The trials run on a local Ray on this machine's cores (fes_bringup.sweeps.runner), or on the
cluster at ``--address``, with the same per-trial results.
"""

import argparse
from dataclasses import dataclass
import math
import sys
import time
from typing import Dict, List, Optional, Sequence

from fes_bringup.sweeps import outcomes, runner as trial_runner
from fes_common.host import describe_machine
from fes_control.controllers.factory import default_parameter_file, load_config
from fes_control.controllers.factory import read_parameter_files
from fes_control.supervisor.session_controller import SessionController
from fes_control.supervisor.state_machine import SupervisorConfig
from fes_plant_sim import batch
from fes_plant_sim.patient import load_named
import numpy as np
from scipy import stats

STRATEGIES = ('open_loop', 'onoff', 'onzoff')
LABELS = {'open_loop': 'open loop', 'onoff': 'On/Off', 'onzoff': 'ONZOFF'}
# 002 III.C: knee end velocity, mean (SD), deg/s, and the rank-sum p of ONZOFF against On/Off.
PAPER = {'onzoff': (67.6, 33.1), 'onoff': (106.9, 16.7)}
PAPER_P = 0.0002
GRAVITY = 9.81


# 002's suggested ranges (II.D), one end each away from the nominal Fig. 4 / Fig. 7
# values of config/controllers/controllers.yaml: (strategy, parameter, value, label).
SENSITIVITY = (
    ('onoff', 'onoff.{leg}.ox_deg', 90.0, 'On/Off Ox A = 90 deg (nominal 100)'),
    ('onoff', 'onoff.{leg}.gradient_1_s', -1.8, 'On/Off gradient -1.8 1/s (nominal -2.0)'),
    ('onoff', 'onoff.{leg}.gradient_1_s', -2.2, 'On/Off gradient -2.2 1/s'),
    ('onoff', 'onoff.{leg}.exit_knee_deg', 80.0, 'On/Off exit C = 80 deg (nominal 70)'),
    ('onzoff', 'onzoff.{leg}.max_velocity_deg_s', 110.0, 'ONZOFF C = 110 deg/s (nominal 120)'),
    ('onzoff', 'onzoff.{leg}.max_velocity_deg_s', 130.0, 'ONZOFF C = 130 deg/s'),
    ('onzoff', 'onzoff.{leg}.ox_low_deg', 0.0, 'ONZOFF D = 0 deg (nominal -10)'),
    ('onzoff', 'onzoff.{leg}.ox_high_deg', 90.0, 'ONZOFF E = 90 deg (nominal 100)'),
    ('onzoff', 'onzoff.{leg}.zone_width_deg_s', 30.0, 'ONZOFF zone width 30 deg/s (nominal 70)'),
    ('onzoff', 'sit_down.{leg}.seat_knee_deg', 90.0, 'ONZOFF SitDown B = 90 deg (nominal 80)'),
)


@dataclass
class Result:
    """One controller's outcomes per trial (NaN: SIT_DOWN never entered, or never seated)."""

    strategy: str
    end_velocity_deg_s: np.ndarray
    wall_s: float
    contact_velocity_deg_s: np.ndarray = None   # knee velocity as the seat starts carrying
    peak_seat_body_weights: np.ndarray = None

    @property
    def valid(self) -> np.ndarray:
        """Return the trials that reached SIT_DOWN."""
        return self.end_velocity_deg_s[np.isfinite(self.end_velocity_deg_s)]


def make_session(values: Dict[str, object], strategy: str,
                 stand_s: float) -> SessionController:
    """Return a session controller that starts standing and sits down after ``stand_s``."""
    cfg = load_config({**values, 'sit_down_strategy': strategy})
    supervisor_cfg = SupervisorConfig(sit_down=cfg.groups['sit_down'],
                                      fallback_ramp_down_s=cfg.fallback_ramp_down_s,
                                      calibrate_on_standing=False)
    return SessionController(cfg, supervisor_cfg, sit_after_standing_s=stand_s,
                             start_standing=True)


def experiment_outcomes(trace: batch.Trace) -> Dict[str, float]:
    """Return what the experiment takes from one trial (run in the worker)."""
    return {'knee_end_velocity_deg_s': outcomes.knee_end_velocity_deg_s(trace),
            'seat_contact_velocity_deg_s': outcomes.seat_contact_velocity_deg_s(trace),
            'peak_seat_force_n': outcomes.peak_seat_force_n(trace)}


def run(values: Dict[str, object], trials: int, seed: int, stand_s: float = 1.0,
        profiles: Sequence[str] = ('p1_paper002_female', 'p2_paper002_male'),
        strategies: Sequence[str] = STRATEGIES, progress: bool = True,
        runner: Optional[object] = None) -> Dict[str, Result]:
    """
    Run the same trials (patients and conditions from ``seed``) with each strategy.

    ``runner``: a started fes_bringup.sweeps.runner.Runner (Ray); default: this process.
    """
    runner = runner if runner is not None else trial_runner.InProcessRunner()
    weights = [load_named(profiles[i % len(profiles)]).mass_kg * GRAVITY for i in range(trials)]
    results = {}
    for strategy in strategies:
        start = time.perf_counter()
        trial_set = trial_runner.TrialSet(
            lambda profile, s=strategy: make_session(values, s, stand_s), experiment_outcomes,
            trials, seed, tuple(profiles))
        bar = batch.Progress(trials, f'{LABELS[strategy]} (seed {seed})') if progress else None
        rows = runner.run([trial_set], bar)[0]
        results[strategy] = Result(
            strategy, np.array([row['knee_end_velocity_deg_s'] for row in rows]),
            time.perf_counter() - start,
            np.array([row['seat_contact_velocity_deg_s'] for row in rows]),
            np.array([row['peak_seat_force_n'] / w for row, w in zip(rows, weights)]))
    return results


def rank_sum_p(a: np.ndarray, b: np.ndarray) -> float:
    """Return the two-sided Wilcoxon rank-sum p-value of two samples."""
    return float(stats.ranksums(a, b).pvalue)


def _mean_sd(values: Optional[np.ndarray], digits: int = 1) -> str:
    if values is None:
        return '-'
    finite = values[np.isfinite(values)]
    if finite.size < 2:
        return '-'
    return f'{finite.mean():.{digits}f} +- {finite.std(ddof=1):.{digits}f}'


def report(results: Dict[str, Result], trials: int, seed: int) -> List[str]:
    """Return the printed table."""
    lines = [f'paper 002 sit-down experiment: {trials} simulated trials per controller, '
             f'seed {seed}', f'machine: {describe_machine()}',
             '| controller | trials reaching SitDown | knee end velocity at SitDown, deg/s '
             '| paper 002 | knee velocity at seat contact, deg/s '
             '| peak seat force, body weights |',
             '|---|---|---|---|---|---|']
    for strategy, result in results.items():
        valid = result.valid
        paper = PAPER.get(strategy)
        paper_text = f'{paper[0]} +- {paper[1]}' if paper else '(not reported)'
        lines.append(f'| {LABELS[strategy]} | {valid.size}/{trials} | {_mean_sd(valid)} | '
                     f'{paper_text} | {_mean_sd(result.contact_velocity_deg_s)} | '
                     f'{_mean_sd(result.peak_seat_body_weights, 2)} |')
    if 'onzoff' in results and 'onoff' in results:
        p = rank_sum_p(results['onzoff'].valid, results['onoff'].valid)
        lines.append(f'Wilcoxon rank-sum ONZOFF vs On/Off: p = {p:.2g} (paper 002: p = '
                     f'{PAPER_P})')
    if 'onoff' in results and 'open_loop' in results:
        p = rank_sum_p(results['onoff'].valid, results['open_loop'].valid)
        lines.append(f'Wilcoxon rank-sum On/Off vs open loop: p = {p:.2g}')
    if 'onzoff' in results and 'onoff' in results:
        seat = [results[s].contact_velocity_deg_s for s in ('onzoff', 'onoff')]
        if all(v is not None for v in seat):
            p = rank_sum_p(*(v[np.isfinite(v)] for v in seat))
            lines.append(f'at seat contact, Wilcoxon rank-sum ONZOFF vs On/Off: p = {p:.2g}')
    lines.append('wall time per controller: ' + ', '.join(
        f'{LABELS[s]} {r.wall_s:.1f} s' for s, r in results.items()))
    return lines


def sensitivity(values: Dict[str, object], trials: int, seed: int, stand_s: float,
                profiles: Sequence[str], nominal: Dict[str, Result],
                progress: bool = True, settings: Optional[Sequence[int]] = None,
                runner: Optional[object] = None) -> List[str]:
    """Rerun the trials with SENSITIVITY settings (all, or these rows); return the table."""
    lines = ['| setting (both legs) | trials reaching SitDown | knee end velocity, deg/s | '
             'change against nominal, deg/s | paired Wilcoxon p | knee velocity at seat '
             'contact, deg/s | peak seat force, body weights |', '|---|---|---|---|---|---|---|']
    chosen = range(len(SENSITIVITY)) if settings is None else settings
    for strategy, key, value, label in (SENSITIVITY[i] for i in chosen):
        changed = dict(values)
        for leg in ('left', 'right'):
            changed[key.format(leg=leg)] = value
        result = run(changed, trials, seed, stand_s, profiles, (strategy,), progress,
                     runner)[strategy]
        base = nominal[strategy].end_velocity_deg_s
        both = np.isfinite(base) & np.isfinite(result.end_velocity_deg_s)
        delta = result.end_velocity_deg_s[both] - base[both]
        p = float(stats.wilcoxon(delta).pvalue) if np.any(delta != 0.0) else 1.0
        lines.append(f'| {label} | {result.valid.size}/{trials} | {_mean_sd(result.valid)} | '
                     f'{delta.mean():+.1f} +- {delta.std(ddof=1):.1f} | {p:.2g} | '
                     f'{_mean_sd(result.contact_velocity_deg_s)} | '
                     f'{_mean_sd(result.peak_seat_body_weights, 2)} |')
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the experiment and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--trials', type=int, default=30, help='trials per controller')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--stand-s', type=float, default=1.0,
                        help='standing time before sitting down is requested, s')
    parser.add_argument('--params-file', action='append', default=None,
                        help='controller parameter YAML (default: config/controllers/'
                        'controllers.yaml); repeatable, later files override')
    parser.add_argument('--profiles', nargs='+',
                        default=['p1_paper002_female', 'p2_paper002_male'],
                        help='patient profiles (config/patients), used in turn')
    parser.add_argument('--strategies', nargs='+', default=list(STRATEGIES),
                        choices=STRATEGIES, help='sitting-down controllers to run')
    parser.add_argument('--sensitivity', action='store_true',
                        help="also rerun the trials over 002's suggested parameter ranges")
    parser.add_argument('--settings', type=int, nargs='+', default=None,
                        help='with --sensitivity: only these rows of the table (0-based)')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    trial_runner.add_arguments(parser)
    args = parser.parse_args(argv)
    trial_runner.check_arguments(parser, args)
    if args.trials < 2:
        parser.error('--trials must be at least 2 (a standard deviation needs two)')
    if not math.isfinite(args.stand_s) or args.stand_s <= 0.0:
        parser.error(f'--stand-s must be a finite time above 0, got {args.stand_s}')
    values = read_parameter_files(args.params_file or [default_parameter_file()])
    with trial_runner.from_arguments(args) as runner:
        results = run(values, args.trials, args.seed, args.stand_s, args.profiles,
                      args.strategies, progress=not args.quiet, runner=runner)
        print('\n'.join(report(results, args.trials, args.seed)), flush=True)
        if args.sensitivity:
            table = sensitivity(values, args.trials, args.seed, args.stand_s, args.profiles,
                                results, not args.quiet, args.settings, runner)
            print('\n'.join(table))
        print(f'trials ran on: {runner.description}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
