"""
The main job repeats itself: two lockstep sessions with the same arguments, the same messages.

``./fes session --stand-s 1`` twice (the whole graph as processes, the emulated stimulator on a
pty, the plant on /clock), then ``fes_recording.bag_compare``: ``stim/command``, ``phase`` and
``plant/truth/joint_states`` must be identical message by message, stamps included, from the
time both recorders certainly ran (the operator waits for the recorder before the stand-up,
which it schedules at least ``START_MARGIN_S`` ahead). The number of deliveries of the emulated
device may differ (keep-alives are written on the wall clock); what the plant integrates may
not.

A stall of the loaded machine of half a second or more brings in the wall-clock guards, which
then change the session, as they must (docs/contracts.md, "Lockstep simulation"; seen here at a
load average of 25 to 31). So, as the soak's ``--tolerant-timing`` does, this test raises those
bounds to 3 s for its own graph: the plant's lockstep wait, the stimulator's clock-stall guard
(to 6 s, ``STIMULATOR_CLOCK_STALL_S``),
its hold (the envelope's in simulated time, never reached while commands come, and the device
I/O's silence bound in wall time) and ack timeout, and the controller's wait for the
supervisor. It judges the lockstep contract, not the machine's load; the production values, and
what a session does with them, are unchanged.
"""

import pathlib
import time

from fes_bringup import graph, session
from fes_recording import bag_compare
import pytest

TOLERANT_S = 3.0
# The stimulator's clock-stall guard waits longer than the plant's lockstep wait, as in every
# lockstep session (graph.LOCKSTEP_CLOCK_STALL_S says why; seen without it: 99 against 100 us at
# the first BUCKLE2 rise).
STIMULATOR_CLOCK_STALL_S = 2.0 * TOLERANT_S
TOLERANT_TIMING = {
    'plant': {'lockstep.wait_timeout_s': TOLERANT_S},
    'stimulator': {'clock_stall_s': STIMULATOR_CLOCK_STALL_S, 'timeout.hold_s': TOLERANT_S,
                   'link.ack_timeout_s': TOLERANT_S},
    'controller': {'lockstep_answer_wait_s': TOLERANT_S},
}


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
        ros_domain_id: int, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    session_graph = graph.session_graph

    def tolerant(options: graph.GraphOptions) -> list:
        specs = session_graph(options)
        for spec in specs:
            spec.params.update(TOLERANT_TIMING.get(spec.executable, {}))
        assert {spec.executable for spec in specs} >= set(TOLERANT_TIMING)
        return specs

    monkeypatch.setattr(graph, 'session_graph', tolerant)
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
