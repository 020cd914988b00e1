"""
The main job repeats itself: two lockstep sessions with the same arguments, the same messages.

``./fes session --stand-s 1`` twice (the whole graph as processes, the emulated stimulator on a
pty, the plant on /clock), then ``fes_recording.bag_compare``: ``stim/command``, ``phase`` and
``plant/truth/joint_states`` must be identical message by message, stamps included, from the
time both recorders certainly ran (the operator waits for the recorder before the stand-up,
which it schedules at least ``START_MARGIN_S`` ahead). The number of deliveries of the emulated
device may differ (keep-alives are written on the wall clock); what the plant integrates may
not.
"""

import pathlib
import time

from fes_bringup import session
from fes_recording import bag_compare
import pytest


def run_session(name: str, directory: pathlib.Path) -> tuple:
    """Run one short session; return its recording and its wall time, s."""
    args = session.parse_args(['--stand-s', '1', '--seed', '0', '--name', name, '--bags-dir',
                               str(directory), '--wall-timeout-s', '120'])
    started = time.monotonic()
    bag = session.run(args)
    return bag, time.monotonic() - started


@pytest.mark.graph
@pytest.mark.slow
def test_two_sessions_with_the_same_arguments_are_the_same(
        ros_domain_id: int, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    first, first_wall_s = run_session('repeat_a', tmp_path)
    second, second_wall_s = run_session('repeat_b', tmp_path)
    output = capsys.readouterr().out
    # Both sessions' requests applied at the samples they named (else nothing could repeat).
    assert output.count('requests as scheduled') == 2, output
    from_s = session.STAND_UP_AT_S - session.START_MARGIN_S
    comparisons = bag_compare.compare(str(first), str(second), from_s=from_s)
    walls = f'wall times {first_wall_s:.1f} s and {second_wall_s:.1f} s'
    assert all(c.identical for c in comparisons), \
        f'{bag_compare.describe(comparisons)}\n{walls}'
    counts = {c.topic: c.count_a for c in comparisons}
    # The stand-up at 5 s, 1 s of standing, the sit-down and a second seated: about 6 s of
    # 100 Hz samples compared on each topic, and at least the phases of one cycle.
    assert counts['/stim/command'] > 500 and counts['/plant/truth/joint_states'] > 500, counts
    assert counts['/phase'] >= 6, counts
    print(f'{bag_compare.describe(comparisons)}\n{walls}')
