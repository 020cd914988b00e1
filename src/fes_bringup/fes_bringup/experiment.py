"""
Paper 002's experiment in simulation: knee end velocity of the three sitting-down controllers.

``python -m fes_bringup.experiment [--trials 30] [--seed 0]`` runs the same ``--trials``
simulated sit-down trials (fes_plant_sim.batch.sit_down_trials: 002's subject 1, who did both
the On/Off and the ONZOFF trials (002 III.A-B), with the arm share, arm reaction, spasticity and
muscle strengths of each trial drawn from the seed; ``--profiles`` adds others) with each
controller: open loop, On/Off, ONZOFF. Every trial starts standing under the standing controller,
sitting down is requested after ``--stand-s`` and the supervisor moves through BUCKLE1, BUCKLE2
and SIT_DOWN on the knee angles (fes_control.supervisor.session_controller). The knee end
velocity is the knee angular velocity as SIT_DOWN is entered, at the same knee angle for every
controller (sit_down.<leg>.seat_knee_deg), as 002 III.C measures it for ONZOFF; left side, as in
002's figures. Printed: mean and SD per controller, the Wilcoxon rank-sum p-value of ONZOFF
against On/Off, and 002's figures beside them (67.6 +- 33.1 against 106.9 +- 16.7 deg/s,
p = 0.0002).
The trials run on a local Ray on this machine's cores (fes_bringup.sweeps.runner), or on the
cluster at ``--address``, with the same per-trial results.
"""

import argparse
from dataclasses import dataclass
import math
import sys
import time
from typing import Dict, List, Optional, Sequence

from fes_bringup.sweeps import runner as trial_runner
from fes_common.host import describe_machine
from fes_control.controllers.factory import default_parameter_file, load_config
from fes_control.controllers.factory import read_parameter_files
from fes_control.controllers.phases import SIT_DOWN
from fes_control.supervisor.session_controller import SessionController
from fes_control.supervisor.state_machine import SupervisorConfig
from fes_plant_sim import batch
import numpy as np
from scipy import stats

STRATEGIES = ('open_loop', 'onoff', 'onzoff')
LABELS = {'open_loop': 'open loop', 'onoff': 'On/Off', 'onzoff': 'ONZOFF'}
# 002 III.C: knee end velocity, mean (SD), deg/s, and the rank-sum p of ONZOFF against On/Off.
PAPER = {'onzoff': (67.6, 33.1), 'onoff': (106.9, 16.7)}
PAPER_P = 0.0002


@dataclass
class Result:
    """Knee end velocities of one controller over the trials (NaN: SIT_DOWN never entered)."""

    strategy: str
    end_velocity_deg_s: np.ndarray
    wall_s: float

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


def knee_end_velocity_deg_s(trace: batch.Trace, knee: str = 'knee_left') -> float:
    """Return the knee velocity (deg/s) of the first period in SIT_DOWN, or NaN if none."""
    for index, phase in enumerate(trace.phase):
        if phase == SIT_DOWN:
            return math.degrees(float(trace.velocities[knee][index]))
    return math.nan


def end_velocity_outcome(trace: batch.Trace) -> Dict[str, float]:
    """Return what the experiment takes from one trial (run in the worker)."""
    return {'knee_end_velocity_deg_s': knee_end_velocity_deg_s(trace)}


def run(values: Dict[str, object], trials: int, seed: int, stand_s: float = 1.0,
        profiles: Sequence[str] = ('p1_paper002_female',),
        strategies: Sequence[str] = STRATEGIES, progress: bool = True,
        runner: Optional[object] = None) -> Dict[str, Result]:
    """
    Run the same trials (patients and conditions from ``seed``) with each strategy.

    ``runner``: a started fes_bringup.sweeps.runner.Runner (Ray); default: this process.
    """
    runner = runner if runner is not None else trial_runner.InProcessRunner()
    results = {}
    for strategy in strategies:
        start = time.perf_counter()
        trial_set = trial_runner.TrialSet(
            lambda profile, s=strategy: make_session(values, s, stand_s), end_velocity_outcome,
            trials, seed, tuple(profiles))
        bar = batch.Progress(trials, f'{LABELS[strategy]} (seed {seed})') if progress else None
        rows = runner.run([trial_set], bar)[0]
        velocities = np.array([row['knee_end_velocity_deg_s'] for row in rows])
        results[strategy] = Result(strategy, velocities, time.perf_counter() - start)
    return results


def rank_sum_p(a: np.ndarray, b: np.ndarray) -> float:
    """Return the two-sided Wilcoxon rank-sum p-value of two samples."""
    return float(stats.ranksums(a, b).pvalue)


def report(results: Dict[str, Result], trials: int, seed: int) -> List[str]:
    """Return the printed table."""
    lines = [f'paper 002 sit-down experiment: {trials} simulated trials per controller, '
             f'seed {seed}', f'machine: {describe_machine()}',
             '| controller | trials reaching SitDown | knee end velocity, deg/s, mean +- SD '
             '| paper 002 |',
             '|---|---|---|---|']
    for strategy, result in results.items():
        valid = result.valid
        paper = PAPER.get(strategy)
        paper_text = f'{paper[0]} +- {paper[1]}' if paper else '(not reported)'
        lines.append(f'| {LABELS[strategy]} | {valid.size}/{trials} | '
                     f'{valid.mean():.1f} +- {valid.std(ddof=1):.1f} | {paper_text} |')
    if 'onzoff' in results and 'onoff' in results:
        p = rank_sum_p(results['onzoff'].valid, results['onoff'].valid)
        lines.append(f'Wilcoxon rank-sum ONZOFF vs On/Off: p = {p:.2g} (paper 002: p = '
                     f'{PAPER_P})')
    if 'onoff' in results and 'open_loop' in results:
        p = rank_sum_p(results['onoff'].valid, results['open_loop'].valid)
        lines.append(f'Wilcoxon rank-sum On/Off vs open loop: p = {p:.2g}')
    lines.append('wall time per controller: ' + ', '.join(
        f'{LABELS[s]} {r.wall_s:.1f} s' for s, r in results.items()))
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
    parser.add_argument('--profiles', nargs='+', default=['p1_paper002_female'],
                        help='patient profiles (config/patients), used in turn')
    parser.add_argument('--quiet', action='store_true', help='no progress bars')
    trial_runner.add_arguments(parser)
    args = parser.parse_args(argv)
    if args.trials < 2:
        parser.error('--trials must be at least 2 (a standard deviation needs two)')
    values = read_parameter_files(args.params_file or [default_parameter_file()])
    with trial_runner.from_arguments(args) as runner:
        results = run(values, args.trials, args.seed, args.stand_s, args.profiles,
                      progress=not args.quiet, runner=runner)
        print('\n'.join(report(results, args.trials, args.seed)))
        print(f'trials ran on: {runner.description}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
