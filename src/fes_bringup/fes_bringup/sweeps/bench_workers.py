"""
Benchmark: the same trials in this process, on a local Ray of 1 worker and of 2 workers.

``./fes bench sweep_workers [--trials 16] [--seed 0]`` runs paper 002's ONZOFF and On/Off
sit-downs (``--trials`` each, drawn from ``--seed``) three ways, prints the wall time of each
(Ray's start-up apart), the speed-up of 2 workers over 1, and whether every trial's outcomes
are identical to the in-process run, bit for bit.
"""

import argparse
import sys
import time
from typing import List, Optional, Sequence

from fes_bringup.sweeps import outcomes, runner
from fes_bringup.sweeps.tune import SitDownSession
from fes_common.host import describe_machine
from fes_control.controllers.factory import default_parameter_file, read_parameter_files


def trial_sets(trials: int, seed: int) -> List[runner.TrialSet]:
    """Return the ONZOFF and On/Off trial sets of paper 002's experiment (subject 1)."""
    values = tuple(sorted(read_parameter_files([default_parameter_file()]).items()))
    return [runner.TrialSet(SitDownSession(values, strategy, 1.0), outcomes.sit_down_outcomes,
                            trials, seed) for strategy in ('onzoff', 'onoff')]


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the comparison and print it."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--trials', type=int, default=16, help='trials per strategy')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    sets = trial_sets(args.trials, args.seed)
    total = sum(s.count for s in sets)
    print(f'{total} sit-down trials (ONZOFF and On/Off, {args.trials} each, seed {args.seed})')
    print(f'machine: {describe_machine()}')
    start = time.perf_counter()
    reference = runner.InProcessRunner().run(sets)
    wall = {'in process': time.perf_counter() - start}
    rows = ['| runner | start-up, s | trials, wall s | trials per s | identical to in process |',
            '|---|---|---|---|---|',
            f'| this process, no Ray | - | {wall["in process"]:.1f} | '
            f'{total / wall["in process"]:.2f} | (reference) |']
    for workers in (1, 2):
        began = time.perf_counter()
        with runner.Runner(workers=workers) as ray_runner:
            started = time.perf_counter()
            results = ray_runner.run(sets)
            wall[workers] = time.perf_counter() - started
        same = 'yes' if results == reference else 'NO'
        rows.append(f'| local Ray, {workers} worker{"s" if workers > 1 else ""} | '
                    f'{started - began:.1f} | {wall[workers]:.1f} | {total / wall[workers]:.2f} '
                    f'| {same} |')
    print('\n'.join(rows))
    print(f'speed-up of 2 workers over 1: {wall[1] / wall[2]:.2f}x (ideal on 2 cores: 2x; '
          'the machine is shared, so compare in one run)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
