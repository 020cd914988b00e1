"""
``./fes bench replay``: offline replay speed, in times real time, over the recorded sessions.

For each bag (default: every bags/*.mcap) the replay with its recorded controller runs
``--repeat`` times. Printed, as medians of the repeats, beside each other:

- baseline: the controller alone, stepped over the already decoded inputs exactly as the
  replay steps it (the floor: a replay cannot be faster than its controller);
- end to end: reading and decoding the MCAP, replaying, comparing (``replay.cli.run_replay``);

each as session time over wall time, and over CPU time of this process (the shared machine's
load inflates wall time, not CPU time), with the machine and its load. ``--profile`` prints
the top entries of one end-to-end run under cProfile.
"""

import argparse
import cProfile
import io
import os
import pathlib
import pstats
import statistics
import time
from typing import Callable, List, Tuple

from fes_common.host import describe_machine
from fes_recording.replay import cli as replay
from fes_recording.replay import open_loop

BAGS = pathlib.Path('bags')


def timed(work: Callable[[], object]) -> Tuple[object, float, float]:
    """Run ``work``; return (its result, wall s, CPU s of this process)."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = work()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def profile(bag: pathlib.Path, lines: int = 15) -> str:
    """Return the top ``lines`` of one end-to-end replay under cProfile, by own time."""
    profiler = cProfile.Profile()
    profiler.enable()
    replay.run_replay(str(bag))
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats('tottime').print_stats(lines)
    return out.getvalue()


def main() -> None:
    """Replay each bag and print its speeds."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bags', nargs='*', help='MCAP files or bag directories '
                        '(default: bags/*.mcap)')
    parser.add_argument('--repeat', type=int, default=7)
    parser.add_argument('--profile', action='store_true',
                        help='print the cProfile top entries of one end-to-end replay')
    args = parser.parse_args()
    bags = [pathlib.Path(b) for b in args.bags] or sorted(BAGS.glob('*.mcap'))
    print(f'machine: {describe_machine()}')
    print(f'load average at start: {" ".join(f"{v:.1f}" for v in os.getloadavg())}')
    print('x real time = recorded session time / time taken; median of '
          f'{args.repeat} runs; wall | CPU')
    print(f'{"bag":40s} {"commands":>8s} {"session_s":>9s}  {"controller alone":>17s}  '
          f'{"end to end":>17s}  {"e2e/controller":>14s}  identical')
    for bag in bags:
        alone: List[Tuple[float, float]] = []
        total: List[Tuple[float, float]] = []
        for _ in range(args.repeat):
            outcome, wall_s, cpu_s = timed(lambda: replay.run_replay(str(bag)))
            total.append((outcome.session_s / wall_s, outcome.session_s / cpu_s))
            session = open_loop.load_session(str(bag))
            factory, parameters = replay.recorded_controller(session.metadata)
            controller = replay.load_factory(factory)(parameters)
            _, wall_s, cpu_s = timed(lambda: open_loop.replay(session, controller))
            alone.append((outcome.session_s / wall_s, outcome.session_s / cpu_s))
        a_wall, a_cpu = (statistics.median(x) for x in zip(*alone))
        t_wall, t_cpu = (statistics.median(x) for x in zip(*total))
        print(f'{bag.name:40s} {outcome.commands:8d} {outcome.session_s:9.2f}  '
              f'{a_wall:7,.0f} | {a_cpu:7,.0f}  {t_wall:7,.0f} | {t_cpu:7,.0f}  '
              f'{t_wall / a_wall:6.2f} | {t_cpu / a_cpu:5.2f}  {outcome.comparison.identical}')
    print(f'load average at end: {" ".join(f"{v:.1f}" for v in os.getloadavg())}')
    if args.profile:
        for bag in bags:
            print(f'--- profile of one end-to-end replay of {bag.name}')
            print(profile(bag))


if __name__ == '__main__':
    main()
