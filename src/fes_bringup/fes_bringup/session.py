"""
``./fes session``: the main job, a simulated closed-loop session of the whole graph.

Starts every node of ``fes_bringup.graph`` as its own process (plant in lockstep on /clock,
emulated stimulator on a pseudo-terminal, stimulator driver, sensor nodes, supervisor, controller,
recorder), on a ROS domain of its own with loopback-only discovery, then plays the operator:
sit, stand up, stand for ``--stand-s`` seconds, sit down. It writes the MCAP to bags/, prints the
summary of ``fes_bringup.session_report`` and writes its plots.
"""

import argparse
import pathlib
import sys
import tempfile
import time
from typing import Callable, Dict, List, Optional

from fes_bringup import graph, session_report
from fes_common.domains import DomainLease, isolated_ros_environment
from fes_common.processes import NodeProcess, stop_all
from fes_common.qos import LATCHED_QOS
from fes_common.ros_env import default_to_localhost_discovery
from fes_control.controllers.factory import read_parameter_files
from fes_msgs.msg import Phase, StimulatorState
from fes_msgs.srv import RequestTransition
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

PHASE_NAMES = {getattr(Phase, name): name for name in (
    'SITTING', 'STANDING_UP', 'STANDING', 'BUCKLE1', 'BUCKLE2', 'SIT_DOWN', 'FAULT', 'ESTOP')}


# Topics the recorder must have joined before the operator asks to stand up.
RECORDED_BEFORE_START = ['/joint_states', '/phase', '/stim/command', '/stim/state',
                         '/stim/delivered', '/plant/truth/joint_states']


class SessionError(RuntimeError):
    """The session could not complete; the message says at which step."""


class Operator:
    """The person at the controls: asks the supervisor for transitions and waits on the phase."""

    def __init__(self, context: Context, wall_timeout_s: float) -> None:
        self.node = Node('session_operator', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.phase: Optional[int] = None
        self.reason = ''
        self.stimulator: Optional[StimulatorState] = None
        self.sim_time_s = 0.0
        self.wall_timeout_s = wall_timeout_s
        self.node.create_subscription(Phase, 'phase', self._on_phase, LATCHED_QOS)
        self.node.create_subscription(StimulatorState, 'stim/state', self._on_stimulator,
                                      LATCHED_QOS)
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        self.client = self.node.create_client(RequestTransition, 'supervisor/request')

    def _on_phase(self, msg: Phase) -> None:
        if msg.phase != self.phase:
            print(f'  t = {self.sim_time_s:6.2f} s  phase {PHASE_NAMES.get(msg.phase, msg.phase)}'
                  f' ({msg.reason})', flush=True)
        self.phase = msg.phase
        self.reason = msg.reason

    def _on_stimulator(self, msg: StimulatorState) -> None:
        self.stimulator = msg

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def wait(self, what: str, predicate: Callable[[], bool], check: Callable[[], None]) -> None:
        """Spin until ``predicate`` holds; ``check`` raises if the graph died."""
        deadline = time.monotonic() + self.wall_timeout_s
        while not predicate():
            if self.phase in (Phase.FAULT, Phase.ESTOP):
                raise SessionError(f'the supervisor entered {PHASE_NAMES[self.phase]} while '
                                   f'waiting for {what}: {self.reason}')
            if time.monotonic() > deadline:
                raise SessionError(f'timed out ({self.wall_timeout_s:.0f} s wall) waiting for '
                                   f'{what}')
            check()
            self.executor.spin_once(timeout_sec=0.05)

    def wait_sim(self, seconds: float, check: Callable[[], None]) -> None:
        """Let ``seconds`` of simulated time pass."""
        end = self.sim_time_s + seconds
        self.wait(f'{seconds} s of simulated time', lambda: self.sim_time_s >= end, check)

    def recording(self, topics: List[str]) -> bool:
        """Return whether the recorder node has subscribed to every one of ``topics``."""
        return all(any(info.node_name == 'recorder'
                       for info in self.node.get_subscriptions_info_by_topic(topic))
                   for topic in topics)

    def request(self, kind: int, check: Callable[[], None]) -> None:
        """Ask the supervisor for a transition; raise if it refuses."""
        self.wait('the supervisor/request service', lambda: self.client.service_is_ready(),
                  check)
        future = self.client.call_async(RequestTransition.Request(request=kind))
        self.wait('the supervisor to answer', future.done, check)
        answer = future.result()
        if not answer.accepted:
            raise SessionError(f'the supervisor refused request {kind}: {answer.message}')

    def close(self) -> None:
        """Destroy the node."""
        self.executor.shutdown()
        self.node.destroy_node()


class Graph:
    """The node processes of a session; stops all of them, recorder first, on exit."""

    def __init__(self, specs: List[graph.NodeSpec], env: Dict[str, str],
                 log_dir: pathlib.Path) -> None:
        self.specs = specs
        self.env = env
        self.log_dir = log_dir
        self.processes: List[NodeProcess] = []

    def start(self) -> None:
        """Start every node, in order."""
        for spec in self.specs:
            log = self.log_dir / f'{spec.executable}.log'
            self.processes.append(NodeProcess(spec.package, spec.executable, self.env,
                                              ros_args=spec.ros_args(), log_path=str(log)))

    def check(self) -> None:
        """Raise if a node process has exited."""
        for spec, process in zip(self.specs, self.processes):
            code = process.process.poll()
            if code is not None:
                raise SessionError(f'node {spec.executable} exited with code {code}; see '
                                   f'{self.log_dir / (spec.executable + ".log")}')

    def stop(self) -> None:
        """Stop the recorder first (it records to the end and finishes its file), then the rest."""
        recorders = [p for p in self.processes if p.command[0].endswith('/recorder')]
        for process in recorders:
            process.stop(timeout_s=10.0)
        stop_all([p for p in reversed(self.processes) if p not in recorders], timeout_s=10.0)


def parse_args(argv: Optional[List[str]]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='./fes session', description=__doc__.split('\n\n')[0])
    parser.add_argument('--patient', default='p1_paper002_female',
                        help='patient profile in config/patients (default: %(default)s)')
    parser.add_argument('--sit-down', default='onzoff', choices=('open_loop', 'onoff', 'onzoff'),
                        help='sit-down controller (default: %(default)s)')
    parser.add_argument('--standing', default='pid', choices=('pid', 'kec'),
                        help='standing controller (default: %(default)s)')
    parser.add_argument('--protocol', default='sciencemode2',
                        choices=('sciencemode1', 'sciencemode2'))
    parser.add_argument('--stand-s', type=float, default=10.0,
                        help='seconds of standing between stand-up and sit-down')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--name', default='', help='session name (default: timestamped)')
    parser.add_argument('--bags-dir', type=pathlib.Path, default=pathlib.Path('bags'))
    parser.add_argument('--plots-dir', type=pathlib.Path, default=None,
                        help='where the figures go (default: out/session_<name>/)')
    parser.add_argument('--wall-timeout-s', type=float, default=120.0,
                        help='give up on a step after this much wall time')
    return parser.parse_args(argv)


def run(args: argparse.Namespace) -> pathlib.Path:
    """Run one session; return the MCAP it recorded."""
    name = args.name or time.strftime('session_%Y%m%d_%H%M%S')
    work = pathlib.Path(tempfile.mkdtemp(prefix='fes_session_'))
    options = graph.GraphOptions(
        patient=args.patient, sit_down_strategy=args.sit_down, standing_strategy=args.standing,
        protocol=args.protocol, stimulator_link=str(work / 'stimulator'),
        bags_dir=args.bags_dir, session_name=name, seed=args.seed)
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    print(f'fes session {name}: patient {args.patient}, sit-down {args.sit_down}, standing '
          f'{args.standing}, {args.protocol}, ROS domain {lease.domain_id}, logs in {work}',
          flush=True)
    nodes = Graph(graph.session_graph(options), env, work)
    # The recorder never overwrites: it picks a free name, so look for the file it adds.
    existing = set(args.bags_dir.glob(f'{name}*.mcap'))
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    operator = Operator(context, args.wall_timeout_s)
    started = time.monotonic()
    try:
        nodes.start()
        check = nodes.check
        operator.wait('the supervisor phase', lambda: operator.phase == Phase.SITTING, check)
        operator.wait('the stimulator link', lambda: operator.stimulator is not None and
                      operator.stimulator.device_state in (StimulatorState.DEVICE_READY,
                                                           StimulatorState.DEVICE_STIMULATING),
                      check)
        # Sit until the recorder records the loop (it subscribes as it discovers topics), so the
        # recording holds every sample and command from before the stand-up on.
        operator.wait('the recorder', lambda: operator.recording(RECORDED_BEFORE_START), check)
        operator.wait_sim(1.0, check)
        operator.request(RequestTransition.Request.STAND_UP, check)
        operator.wait('standing', lambda: operator.phase == Phase.STANDING, check)
        operator.wait_sim(args.stand_s, check)
        operator.request(RequestTransition.Request.SIT_DOWN, check)
        operator.wait('sitting', lambda: operator.phase == Phase.SITTING, check)
        operator.wait_sim(1.0, check)
    finally:
        wall_s = time.monotonic() - started
        operator.close()
        rclpy.try_shutdown(context=context)
        nodes.stop()
        lease.release()
    written = sorted(set(args.bags_dir.glob(f'{name}*.mcap')) - existing,
                     key=lambda path: path.stat().st_mtime)
    if not written:
        raise SessionError(f'the recorder wrote no {name}*.mcap in {args.bags_dir}; see '
                           f'{work}/recorder.log')
    bag = written[-1]
    print(f'session done in {wall_s:.1f} s of wall time; recorded {bag}', flush=True)
    return bag


def main(argv: Optional[List[str]] = None) -> int:
    """Run the main job and print its summary."""
    default_to_localhost_discovery()
    args = parse_args(argv)
    try:
        bag = run(args)
    except SessionError as error:
        print(f'fes session FAILED: {error}', file=sys.stderr)
        return 1
    plots = args.plots_dir or pathlib.Path('out') / bag.stem
    report = session_report.analyse(str(bag))
    print(session_report.format_summary(report))
    params = read_parameter_files(graph.GraphOptions().controller_params)
    for path in session_report.write_plots(report, plots, args.sit_down, params):
        print(f'  figure: {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
