"""
Benchmark: the same trials in this process, on a local Ray of 1 worker and of 2 workers.

``./fes bench sweep_workers [--trials 16] [--seed 0] [--repeats 2]`` runs paper 002's ONZOFF
and On/Off sit-downs (``--trials`` each, drawn from ``--seed``) in this process once, then on a
local Ray of 1 and of 2 workers in turn, ``--repeats`` times (1, 2, 1, 2, ...: pairs taken close
together, as the machine's speed drifts). Printed per run: the start-up (Ray, and two trials
per worker that make each worker import the plant), the wall time of the trials, the CPU
seconds the trials themselves took (CPU / wall: the cores the trials got; near 1 and 2 on an
idle machine), the one-minute load average, and whether every trial's outcomes are identical
to the in-process run, bit for bit; then the speed-up of 2 workers over 1 per pair and its
median. On a machine shared with other jobs the speed-up is what the cores left give.
"""

import argparse
import dataclasses
import os
import statistics
import sys
import time
from typing import List, Optional, Sequence, Tuple

from fes_bringup.sweeps import outcomes, runner
from fes_bringup.sweeps.tune import SitDownSession
from fes_common.host import describe_machine
from fes_control.controllers.factory import default_parameter_file, read_parameter_files


def trial_sets(trials: int, seed: int) -> List[runner.TrialSet]:
    """Return the ONZOFF and On/Off trial sets of paper 002's experiment (subject 1)."""
    values = tuple(sorted(read_parameter_files([default_parameter_file()]).items()))
    return [runner.TrialSet(SitDownSession(values, strategy, 1.0), outcomes.sit_down_outcomes,
                            trials, seed) for strategy in ('onzoff', 'onoff')]


def timed(trial_runner: object, sets: Sequence[runner.TrialSet]
          ) -> Tuple[List[List[runner.Outcomes]], float, float]:
    """Return the outcome table, the wall seconds and the trials' summed CPU seconds."""
    start = time.perf_counter()
    results = list(trial_runner.results(sets))
    wall = time.perf_counter() - start
    table = runner.collect(sets, iter(results), None)
    return table, wall, sum(result.cpu_s for _, result in results)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the comparison and print it."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--trials', type=int, default=16, help='trials per strategy')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--repeats', type=int, default=2, help='pairs of 1- and 2-worker runs')
    args = parser.parse_args(argv)
    if args.trials < 1 or args.repeats < 1:
        parser.error('--trials and --repeats must be at least 1')
    sets = trial_sets(args.trials, args.seed)
    total = sum(s.count for s in sets)
    print(f'{total} sit-down trials (ONZOFF and On/Off, {args.trials} each, seed {args.seed})')
    print(f'machine: {describe_machine()}')
    reference, wall, cpu = timed(runner.InProcessRunner(), sets)
    rows = ['| run | runner | start-up, s | trials, wall s | trials, CPU s | CPU / wall | '
            'load average | identical to in process |', '|---|---|---|---|---|---|---|---|',
            f'| 0 | this process, no Ray | - | {wall:.1f} | {cpu:.1f} | {cpu / wall:.2f} | '
            f'{os.getloadavg()[0]:.1f} | (reference) |']
    walls = {1: [], 2: []}
    for repeat in range(args.repeats):
        for workers in (1, 2):
            began = time.perf_counter()
            with runner.Runner(workers=workers) as ray_runner:
                # Each worker imports the stack (Pinocchio, the plant) with its first trial:
                # start-up, not throughput.
                ray_runner.run([dataclasses.replace(sets[0], count=2 * workers)])
                started = time.perf_counter()
                table, wall, cpu = timed(ray_runner, sets)
            walls[workers].append(wall)
            same = 'yes' if runner.identical(table, reference) else 'NO'
            rows.append(f'| {repeat + 1} | local Ray, {workers} worker{"s" * (workers > 1)} | '
                        f'{started - began:.1f} | {wall:.1f} | {cpu:.1f} | {cpu / wall:.2f} | '
                        f'{os.getloadavg()[0]:.1f} | {same} |')
    print('\n'.join(rows))
    ratios = [one / two for one, two in zip(walls[1], walls[2])]
    print('wall-time speed-up of 2 workers over 1, per pair: '
          + ', '.join(f'{r:.2f}x' for r in ratios)
          + f'; median {statistics.median(ratios):.2f}x (2 cores: at most 2x, less while '
          'other jobs share them)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
