"""
The experiment runner on a local Ray that this module starts itself (two worker processes).

A small sweep (two ONZOFF parameter sets, two trials each) gives the same per-trial results
on Ray as in this process, from both workers; nothing Ray starts listens beyond loopback; usage
statistics are off; a trial's error reaches the caller.
"""

import os
import re
import subprocess
from typing import Iterator, Set

from fes_bringup.sweeps import outcomes, runner
from fes_bringup.sweeps.tune import SitDownSession
from fes_control.controllers.factory import default_parameter_file, read_parameter_files
import pytest

pytestmark = pytest.mark.slow
VALUES = read_parameter_files([default_parameter_file()])
LOOPBACK = ('127.0.0.1', '[::ffff:127.0.0.1]', '[::1]')


def onzoff(**changes: float) -> runner.TrialSet:
    values = dict(VALUES)
    for name, value in changes.items():
        values.update({f'onzoff.{leg}.{name}': value for leg in ('left', 'right')})
    session = SitDownSession(tuple(sorted(values.items())), 'onzoff', 1.0)
    # Seed 2: both trials end seated within about 3 s of simulated time.
    return runner.TrialSet(session, outcomes.sit_down_outcomes, count=2, seed=2)


SWEEP = [onzoff(), onzoff(zone_width_deg_s=40.0, max_velocity_deg_s=110.0)]


@pytest.fixture(scope='module')
def local_ray() -> Iterator[runner.Runner]:
    with runner.Runner(workers=2) as started:
        yield started


def descendants(root: int) -> Set[int]:
    """Return ``root`` and every process below it (Ray's processes are this test's children)."""
    children = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as stat:
                    parent = int(stat.read().rsplit(')', 1)[1].split()[1])
            except OSError:
                continue
            children.setdefault(parent, []).append(int(entry))
    found, todo = set(), [root]
    while todo:
        pid = todo.pop()
        found.add(pid)
        todo.extend(children.get(pid, []))
    return found


def test_a_small_sweep_on_two_workers_equals_the_same_trials_in_this_process(
        local_ray: runner.Runner) -> None:
    results = list(local_ray.results(SWEEP))
    on_ray = runner.collect(SWEEP, iter(results), None)
    here = runner.InProcessRunner().run(SWEEP)
    assert runner.identical(on_ray, here)      # bit for bit, every outcome of every trial
    assert not runner.identical(on_ray[:1], on_ray[1:])   # and the two parameter sets differ
    assert all(row['seated'] == 1.0 for rows in here for row in rows), here
    pids = {result.worker_pid for _, result in results}
    assert len(pids) == 2 and os.getpid() not in pids, pids
    assert not any(result.rclpy_loaded for _, result in results)
    assert sorted(task for task, _ in results) == runner.all_tasks(SWEEP)


def test_every_socket_ray_opened_is_on_loopback(local_ray: runner.Runner) -> None:
    import ray
    assert ray.get_runtime_context().gcs_address.startswith('127.0.0.1:')
    ours = descendants(os.getpid())
    names = set()
    for flags in ('-tlnpH', '-ulnpH'):
        listing = subprocess.run(['ss', flags], capture_output=True, text=True, check=True)
        for line in listing.stdout.splitlines():
            pids = {int(p) for p in re.findall(r'pid=(\d+)', line)}
            if not pids & ours:
                continue
            local = line.split()[3]
            assert local.startswith(LOOPBACK), line
            names.update(re.findall(r'\(\("([^"]+)"', line))
    # The check saw Ray's own servers, not nothing.
    assert {'gcs_server', 'raylet'} <= names, names


def test_usage_statistics_are_off(local_ray: runner.Runner) -> None:
    from ray._common.usage import usage_lib
    assert os.environ['RAY_USAGE_STATS_ENABLED'] == '0'
    assert not usage_lib.usage_stats_enabled()


def failing_measure(trace: object) -> dict:
    raise ValueError('measure failed on purpose')


def test_a_trial_that_raises_stops_the_run_with_its_error(local_ray: runner.Runner) -> None:
    broken = runner.TrialSet(SWEEP[0].make_controller, failing_measure, count=1, seed=0)
    with pytest.raises(Exception, match='measure failed on purpose'):
        local_ray.run([broken])


def test_a_second_runner_in_the_same_process_is_refused(local_ray: runner.Runner) -> None:
    with pytest.raises(RuntimeError, match='already initialised'):
        runner.Runner(workers=1).start()
