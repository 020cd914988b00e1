"""
Independent batch trials on Ray: a local Ray on this machine by default, a cluster when given.

A ``TrialSet`` is ``count`` sit-down trials drawn from one seed with one controller; trial i of a
set depends only on the set and i (its conditions and sensor noise come from the i-th child of
the seed, as in fes_plant_sim.batch.run_trials), so results are the same whatever the number of
workers, the order in which they finish, and on a re-run. ``run_sit_down_trial`` is the one
place that calls the batch API; each trial returns what the set's ``measure`` takes from its
trace (a dict of floats), not the trace, so little crosses the network.

Local Ray (no address) binds every service to the loopback interface: Ray takes the outward
address of the machine as its node address unless told that this is no cluster, and the
environment variable it reads for that (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``) must be set
before ``ray`` is imported, so ``ray`` is imported here only when a runner starts. Usage
statistics are off. Workers never import rclpy (checked on every result).
"""

import argparse
from dataclasses import dataclass
import ipaddress
import math
import os
import shutil
import struct
import sys
import tempfile
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple

from fes_plant_sim import batch
from fes_plant_sim.patient import load_named, Profile

# What a measure returns for one trial: named outcomes (floats, NaN where undefined).
Outcomes = Dict[str, float]
# The object store only carries trial sets and outcome dicts: its minimum size is plenty.
OBJECT_STORE_BYTES = 100 * 1024 * 1024
LOCAL_START_ATTEMPTS = 3
LOCAL_RAY_ENVIRONMENT = {
    'RAY_USAGE_STATS_ENABLED': '0',
    # Ray's node address is the loopback address only when it is told this is no cluster.
    'RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER': '0',
}


@dataclass(frozen=True)
class TrialSet:
    """
    ``count`` sit-down trials from ``seed``, each measured by ``measure``.

    ``make_controller(profile)`` builds a fresh controller per trial and ``measure(trace)``
    returns its outcomes; both run in the worker, so they must be picklable (module-level
    functions, dataclass instances, or lambdas, which Ray pickles by value). Trial i uses
    profile i mod len(profiles); ``vary=False`` runs every trial in the profile's nominal
    conditions (only the sensor noise seed still differs).
    """

    make_controller: Callable[[Profile], Any]
    measure: Callable[[batch.Trace], Outcomes]
    count: int
    seed: int
    profiles: Tuple[str, ...] = ('p1_paper002_female',)
    vary: bool = True
    duration_s: float = 8.0


@dataclass(frozen=True)
class TrialResult:
    """The outcomes of one trial, where it ran and the CPU time it took there."""

    outcomes: Outcomes
    worker_pid: int
    rclpy_loaded: bool
    cpu_s: float


def run_sit_down_trial(trial_set: TrialSet, index: int) -> batch.Trace:
    """Run trial ``index`` of ``trial_set`` as batch.sit_down_trials would, and return it."""
    profile = load_named(trial_set.profiles[index % len(trial_set.profiles)])
    conditions, noise_seed = batch.draw_trial(profile, batch.trial_seed(trial_set.seed, index),
                                              trial_set.vary)
    return batch.run_trial(profile, trial_set.make_controller(profile), trial_set.duration_s,
                           posture='standing', conditions=conditions, seed=noise_seed,
                           stop_when_seated=True)


def measure_trial(trial_set: TrialSet, index: int) -> TrialResult:
    """Run and measure one trial (the task each worker runs)."""
    trace = run_sit_down_trial(trial_set, index)
    outcomes = trial_set.measure(trace)
    return TrialResult({name: float(value) for name, value in outcomes.items()}, os.getpid(),
                       'rclpy' in sys.modules, trace.cpu_s)


# A task: (position of its trial set in the list given to ``Runner.run``, trial index).
Task = Tuple[int, int]


class Runner:
    """
    Run trials on Ray (a local cluster of ``workers`` CPUs, or the cluster at ``address``).

    ``address=None`` starts a private local Ray, stopped again on ``close``; an address
    (``HOST:6379``, from a machine of the cluster) connects to a running cluster, whose nodes
    must have this workspace set up (``./fes setup``) and be started from its shell, and
    ``close`` only disconnects. ``workers`` is for a local Ray (default: this machine's
    cores). Use as a context manager.
    """

    def __init__(self, address: Optional[str] = None, workers: Optional[int] = None) -> None:
        if workers is not None and workers < 1:
            raise ValueError(f'workers must be at least 1, got {workers}')
        if address is not None and workers is not None:
            raise ValueError('workers is for a local Ray; a cluster uses the CPUs it has')
        self.address = address
        self.workers = workers if workers is not None or address is not None else os.cpu_count()
        self._temp_dir: Optional[str] = None
        self._ray: Any = None

    def __enter__(self) -> 'Runner':
        """Start or connect to Ray."""
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        """Stop (local) or disconnect from (cluster) Ray."""
        self.close()

    @property
    def description(self) -> str:
        """Say where the trials run."""
        if self.address is None:
            return f'local Ray, {self.workers} worker processes, loopback only'
        return f'Ray cluster at {self.address}'

    def start(self) -> None:
        """Start a private local Ray on the loopback interface, or connect to ``address``."""
        if self.address is None or on_loopback(self.address):
            # Without it Ray also rewrites a loopback cluster address to the outward one.
            os.environ.update(LOCAL_RAY_ENVIRONMENT)
        else:
            os.environ['RAY_USAGE_STATS_ENABLED'] = '0'
        import ray  # noqa: I100 (imported here: the environment above must come first)
        from ray._private import ray_constants
        if (self.address is None or on_loopback(self.address)) and \
                ray_constants.ENABLE_RAY_CLUSTER:
            raise RuntimeError('ray was imported before the runner set '
                               'RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0: a local Ray would listen '
                               'on the outward address; start the runner before importing ray')
        if ray.is_initialized():
            raise RuntimeError('Ray is already initialised in this process')
        if self.address is None:
            self._start_local(ray)
        else:
            ray.init(address=self.address, logging_level='WARNING')
        self._ray = ray
        # A trial is a pure function of its set and index: rerun it if its worker died.
        self._task = ray.remote(num_cpus=1, max_retries=2)(measure_trial)

    def _start_local(self, ray: Any) -> None:
        """
        Start the local Ray, again if it timed out.

        Ray gives its raylet a fixed 30 s to register; on a machine loaded several times over
        (seen at a load average of 20 on 2 cores) that is not always enough.
        """
        for attempt in range(1, LOCAL_START_ATTEMPTS + 1):
            self._temp_dir = tempfile.mkdtemp(prefix='fes-ray-')
            try:
                ray.init(address='local', num_cpus=self.workers, include_dashboard=False,
                         object_store_memory=OBJECT_STORE_BYTES, _temp_dir=self._temp_dir,
                         _node_ip_address='127.0.0.1', logging_level='WARNING')
                return
            except Exception as error:  # noqa: B902 (Ray raises a bare Exception for this)
                ray.shutdown()
                shutil.rmtree(self._temp_dir, ignore_errors=True)
                self._temp_dir = None
                if 'timed out during startup' not in str(error) or \
                        attempt == LOCAL_START_ATTEMPTS:
                    raise
                print(f'local Ray did not start in time (attempt {attempt} of '
                      f'{LOCAL_START_ATTEMPTS}, load average {os.getloadavg()[0]:.0f}); '
                      'starting it again', file=sys.stderr)

    def close(self) -> None:
        """Shut Ray down in this process (a local Ray stops; a cluster keeps running)."""
        if self._ray is not None:
            self._ray.shutdown()
            self._ray = None
        if self._temp_dir is not None:
            shutil.rmtree(self._temp_dir, ignore_errors=True)
            self._temp_dir = None

    def results(self, trial_sets: Sequence[TrialSet],
                tasks: Optional[Sequence[Task]] = None) -> Iterator[Tuple[Task, TrialResult]]:
        """
        Yield ``((set position, trial index), result)`` for each task as it finishes.

        Default tasks: every trial of every set. A trial that raises stops the run with its
        error; a worker that imported rclpy is an error too.
        """
        if self._ray is None:
            raise RuntimeError('the runner is not started (use it as a context manager)')
        ray = self._ray
        tasks = list(tasks) if tasks is not None else all_tasks(trial_sets)
        shared = [ray.put(trial_set) for trial_set in trial_sets]
        pending = {self._task.remote(shared[position], index): (position, index)
                   for position, index in tasks}
        try:
            while pending:
                # Whatever has finished within a moment, at least one result per round.
                done, _ = ray.wait(list(pending), num_returns=min(len(pending), 64),
                                   timeout=0.2)
                if not done:
                    done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    task = pending.pop(ref)
                    yield task, checked(task, ray.get(ref))
        finally:
            for ref in pending:
                ray.cancel(ref)

    def run(self, trial_sets: Sequence[TrialSet],
            progress: Optional[batch.Progress] = None) -> List[List[Outcomes]]:
        """Return the outcomes of every trial of every set, ``[set][trial]``, in index order."""
        return collect(trial_sets, self.results(trial_sets), progress)


class InProcessRunner:
    """The same interface without Ray: every trial in this process, one after another."""

    description = 'this process, no Ray'

    def __enter__(self) -> 'InProcessRunner':
        """Nothing to start."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Nothing to stop."""

    def results(self, trial_sets: Sequence[TrialSet],
                tasks: Optional[Sequence[Task]] = None) -> Iterator[Tuple[Task, TrialResult]]:
        """Yield ``(task, result)`` in task order (see Runner.results)."""
        for position, index in (tasks if tasks is not None else all_tasks(trial_sets)):
            yield (position, index), measure_trial(trial_sets[position], index)

    def run(self, trial_sets: Sequence[TrialSet],
            progress: Optional[batch.Progress] = None) -> List[List[Outcomes]]:
        """Return the outcomes of every trial of every set (see Runner.run)."""
        return collect(trial_sets, self.results(trial_sets), progress)


def on_loopback(address: str) -> bool:
    """Return whether a cluster address (``HOST:PORT``) names this machine's loopback."""
    host = address.rsplit(':', 1)[0].strip('[]')
    if host == 'localhost':
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def all_tasks(trial_sets: Sequence[TrialSet]) -> List[Task]:
    """Return every (set position, trial index) of the sets, set by set."""
    return [(position, index) for position, trial_set in enumerate(trial_sets)
            for index in range(trial_set.count)]


def checked(task: Task, result: TrialResult) -> TrialResult:
    """Return ``result`` unless its worker had imported rclpy (workers must stay ROS-free)."""
    if result.rclpy_loaded:
        raise RuntimeError(f'trial {task} ran in a worker that had imported rclpy '
                           f'(pid {result.worker_pid})')
    return result


def collect(trial_sets: Sequence[TrialSet], results: Iterator[Tuple[Task, TrialResult]],
            progress: Optional[batch.Progress]) -> List[List[Outcomes]]:
    """Place each result at its set and index, drawing the progress bar as they come."""
    table: List[List[Optional[Outcomes]]] = [[None] * s.count for s in trial_sets]
    for done, ((position, index), result) in enumerate(results, 1):
        table[position][index] = result.outcomes
        if progress is not None:
            progress.update(done)
    return table  # type: ignore[return-value]  (every slot is filled)


def identical(a: Sequence[Sequence[Outcomes]], b: Sequence[Sequence[Outcomes]]) -> bool:
    """Return whether two tables of outcomes are equal bit for bit (NaN equal to NaN)."""
    def same(x: float, y: float) -> bool:
        return struct.pack('<d', x) == struct.pack('<d', y) or (math.isnan(x) and math.isnan(y))
    return len(a) == len(b) and all(
        len(rows_a) == len(rows_b) and all(
            row_a.keys() == row_b.keys() and all(same(row_a[k], row_b[k]) for k in row_a)
            for row_a, row_b in zip(rows_a, rows_b))
        for rows_a, rows_b in zip(a, b))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --address, --workers and --in-process to a command's arguments."""
    group = parser.add_argument_group('where the trials run (default: a local Ray)')
    group.add_argument('--address', default=None,
                       help='address of a running Ray cluster (HOST:6379; run the command on '
                       'one of its machines); default: start a local Ray on this machine, '
                       'loopback only')
    group.add_argument('--workers', type=int, default=None,
                       help='worker processes of the local Ray (default: the CPU count)')
    group.add_argument('--in-process', action='store_true',
                       help='no Ray: run the trials one after another in this process')


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse, as a usage error, what ``from_arguments`` could not run."""
    if args.workers is not None and args.workers < 1:
        parser.error(f'--workers must be at least 1, got {args.workers}')
    if args.in_process and (args.address is not None or args.workers is not None):
        parser.error('--in-process runs without Ray: no --address or --workers')
    if args.address is not None and args.workers is not None:
        parser.error('--workers is for a local Ray; a cluster uses the CPUs it has')


def from_arguments(args: argparse.Namespace) -> Any:
    """Return the runner the parsed arguments ask for (not yet started)."""
    if args.in_process:
        if args.address is not None or args.workers is not None:
            raise ValueError('--in-process runs without Ray: no --address or --workers')
        return InProcessRunner()
    return Runner(args.address, args.workers)
