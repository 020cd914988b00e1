"""
``./fes bench replay``: offline replay speed, in times real time, over the recorded sessions.

For each bag (default: every bags/*.mcap), the replay with its recorded controller runs
``--repeat`` times; printed are the recorded session time the stepped samples span, the
controller-only speed (session time over the wall time of the controller steps) and the
end-to-end speed (decoding the MCAP, replaying, comparing, over the same session time), the
median of the repeats, with the machine. Figures are noisy on a shared machine.
"""

import argparse
import pathlib
import statistics
import time

from fes_common.host import describe_machine
from fes_recording.replay import cli as replay

BAGS = pathlib.Path('bags')


def main() -> None:
    """Replay each bag and print its speeds."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('bags', nargs='*', help='MCAP files (default: bags/*.mcap)')
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args()
    bags = [pathlib.Path(b) for b in args.bags] or sorted(BAGS.glob('*.mcap'))
    print(f'machine: {describe_machine()}')
    print('bag  samples  session_s  controller_x_real_time  end_to_end_x_real_time  identical')
    for bag in bags:
        controller_speeds, total_speeds = [], []
        for _ in range(args.repeat):
            start = time.perf_counter()
            outcome = replay.run_replay(str(bag))
            total = time.perf_counter() - start
            controller_speeds.append(outcome.session_s / outcome.wall_s)
            total_speeds.append(outcome.session_s / total)
        print(f'{bag.name}  {outcome.commands}  {outcome.session_s:.2f}  '
              f'{statistics.median(controller_speeds):,.0f}  '
              f'{statistics.median(total_speeds):,.0f}  {outcome.comparison.identical}')


if __name__ == '__main__':
    main()
