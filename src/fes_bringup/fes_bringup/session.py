"""
``./fes session``: the main job, a simulated closed-loop session of the whole graph.

Starts every node of ``fes_bringup.graph`` as its own process (plant in lockstep on /clock,
emulated stimulator on a pseudo-terminal, stimulator driver, sensor nodes, supervisor, controller,
recorder; with ``--live-view`` the Foxglove server), on the user's ROS_DOMAIN_ID or, when it is
unset, a domain of its own, then plays the operator: sit, stand up, stand for ``--stand-s``
seconds, sit down. It writes the MCAP to bags/, prints the summary of
``fes_bringup.session_report`` and writes its plots.

Its arguments, the patient and the controller files are checked before any node starts. A first
Ctrl-C (or SIGTERM, SIGHUP) sits the patient down, or cancels a stand-up not yet begun, and ends
the session with its summary; a second stops the stimulation at once (emergency stop) and ends
it.
"""

import argparse
import os
import pathlib
import signal
import socket
import sys
import tempfile
import time
from typing import Callable, Dict, List, Optional, TextIO, Tuple, Union

from builtin_interfaces.msg import Time
from fes_bringup import graph, session_report
from fes_common.contract import phase_name, PROTOCOLS, SIT_DOWN_PHASES, STANDING_PHASES
from fes_common.domains import DomainLease, session_domain, session_environment, UserDomain
from fes_common.nodes import Node
from fes_common.processes import NodeProcess, stop_all
from fes_common.qos import LATCHED_QOS
from fes_common.ros_env import default_to_localhost_discovery, udp_loopback_profile
from fes_control.controllers.factory import read_parameter_files
from fes_msgs.msg import Phase, StimulatorState
from fes_msgs.srv import RequestTransition
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

# Exit status after a second Ctrl-C (the shell's convention for SIGINT).
EXIT_STOPPED = 130
# How long the emergency stop of a second Ctrl-C waits for the stimulator's answer, s.
ESTOP_ANSWER_TIMEOUT_S = 2.0
# The Foxglove layout that shows a session (in the repository).
FOXGLOVE_LAYOUT = 'docs/foxglove/session_layout.json'


# The least simulated time between the graph being up and the stand-up it schedules, s: the
# request must reach the supervisor before its sample (chosen: 50 control periods).
START_MARGIN_S = 0.5
# How long the emulated stimulator may take to make its pseudo-terminal, s (about 1 s here).
EMULATOR_PORT_TIMEOUT_S = 30.0
# How far ahead of its simulated time the operator sends a request, s (the supervisor takes
# them up to 60 s ahead; a request must reach it before its sample, chosen).
SCHEDULE_AHEAD_S = 10.0
# The default simulated time of the stand-up, s: after the graph is up on a loaded machine.
STAND_UP_AT_S = 5.0
# A scheduled request applies at the first sample at or after its time: at most one period late.
APPLIED_WITHIN_S = 0.011
# Topics the recorder must have joined before the operator asks to stand up.
RECORDED_BEFORE_START = ['/joint_states', '/phase', '/stim/command', '/stim/state',
                         '/stim/delivered', '/plant/truth/joint_states']


def say(text: str, stream: Optional[TextIO] = None) -> None:
    """
    Print a line for the operator; never fail because the terminal or pipe went away.

    ``./fes session | tee log`` and Ctrl-C: the terminal signals tee too, and the session's
    next print would raise BrokenPipeError out of the sit-down it is running.
    """
    stream = stream or sys.stdout
    try:
        print(text, file=stream, flush=True)
    except (OSError, ValueError):
        if stream is sys.stdout:   # and nothing more, not even at exit
            sys.stdout = open(os.devnull, 'w')


class SessionError(RuntimeError):
    """The session could not complete; the message says at which step."""


class SitDownRequested(Exception):
    """The operator pressed Ctrl-C once: sit the patient down and finish."""


class StopRequested(Exception):
    """The operator pressed Ctrl-C again: stop the stimulation at once."""


class StopSignals:
    """
    SIGINT, SIGTERM and SIGHUP handler of the session: counts them; the operator's loop acts.

    Each asks for the same as a Ctrl-C: the first sits the patient down and ends the session
    normally, the second stops the stimulation at once. Neither a service manager's SIGTERM nor
    a closed terminal's SIGHUP may drop a standing patient.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.presses = 0
        self.raised = 0

    def __call__(self, signum: int, frame: object) -> None:
        self.presses += 1
        what = 'Ctrl-C' if signum == signal.SIGINT else signal.Signals(signum).name
        if self.presses == 1:
            say(f'\n{what}: sitting the patient down, then the summary (Ctrl-C or SIGTERM again '
                'stops the stimulation at once)')
        elif self.presses == 2:
            say(f'\n{what} again: emergency stop, stimulation off')

    def check(self) -> None:
        """Raise once for each press not yet acted on."""
        if self.presses > self.raised:
            self.raised = self.presses
            raise StopRequested() if self.presses >= 2 else SitDownRequested()


class Operator:
    """The person at the controls: asks the supervisor for transitions and waits on the phase."""

    def __init__(self, context: Context, wall_timeout_s: float,
                 stop_signals: Optional[StopSignals] = None) -> None:
        self.node = Node('session_operator', context=context)
        self.stop_signals = stop_signals or StopSignals()
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.phase: Optional[int] = None
        self.phase_stamp_s = 0.0   # stamp of the last transition: the sample it was decided on
        self.transitions: List[Tuple[float, int]] = []
        self.reason = ''
        self.stimulator: Optional[StimulatorState] = None
        self.sim_time_s = 0.0
        self.wall_timeout_s = wall_timeout_s
        self.pending: Optional[int] = None   # the request whose answer has not come
        self.node.create_subscription(Phase, 'phase', self._on_phase, LATCHED_QOS)
        self.node.create_subscription(StimulatorState, 'stim/state', self._on_stimulator,
                                      LATCHED_QOS)
        self.node.create_subscription(Clock, '/clock', self._on_clock, 10)
        self.client = self.node.create_client(RequestTransition, 'supervisor/request')
        self.estop_client = self.node.create_client(Trigger, 'emergency_stop')

    def _on_phase(self, msg: Phase) -> None:
        if msg.phase != self.phase:
            say(f'  t = {self.sim_time_s:6.2f} s  phase {phase_name(msg.phase)} ({msg.reason})')
        self.phase = msg.phase
        self.phase_stamp_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.transitions.append((self.phase_stamp_s, msg.phase))
        self.reason = msg.reason

    def _on_stimulator(self, msg: StimulatorState) -> None:
        self.stimulator = msg

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time_s = msg.clock.sec + msg.clock.nanosec * 1e-9

    def wait(self, what: str, predicate: Callable[[], bool], check: Callable[[], None]) -> None:
        """Spin until ``predicate`` holds; ``check`` raises if the graph died."""
        deadline = time.monotonic() + self.wall_timeout_s
        while not predicate():
            self.stop_signals.check()
            if self.phase in (Phase.FAULT, Phase.ESTOP):
                raise SessionError(f'the supervisor entered {phase_name(self.phase)} while '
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

    def request(self, kind: int, check: Callable[[], None],
                at_s: float = 0.0) -> RequestTransition.Response:
        """
        Ask the supervisor for a transition; return its answer; raise if it refuses.

        With ``at_s``, the transition applies at the first sample stamped at or after that
        simulated time, and the answer comes once it has been applied; until then ``pending``
        is the request (also when a stop signal interrupted the wait).
        """
        self.wait('the supervisor/request service', lambda: self.client.service_is_ready(),
                  check)
        apply_at = Time(sec=int(at_s), nanosec=int(round((at_s - int(at_s)) * 1e9)))
        future = self.client.call_async(RequestTransition.Request(request=kind,
                                                                  apply_at=apply_at))
        self.pending = kind
        self.wait('the supervisor to answer', future.done, check)
        self.pending = None
        answer = future.result()
        if not answer.accepted:
            raise SessionError(f'the supervisor refused request {kind}: {answer.message}')
        return answer

    def emergency_stop(self) -> str:
        """
        Call the stimulator's emergency_stop; wait until its state shows the stop; say how it went.

        The nodes are stopped only afterwards, so the recording ends with the stop in effect.
        """
        if not self.estop_client.service_is_ready():
            return "the stimulator's emergency_stop service is not up; stopping every node"
        future = self.estop_client.call_async(Trigger.Request())
        deadline = time.monotonic() + ESTOP_ANSWER_TIMEOUT_S
        while not future.done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        if not future.done():
            return (f'the stimulator did not answer the emergency stop within '
                    f'{ESTOP_ANSWER_TIMEOUT_S} s; stopping every node')
        answer = future.result()
        while (time.monotonic() < deadline and (
                self.stimulator is None or
                self.stimulator.envelope_state != StimulatorState.ENVELOPE_ESTOP)):
            self.executor.spin_once(timeout_sec=0.05)
        confirmed = self.stimulator is not None and \
            self.stimulator.envelope_state == StimulatorState.ENVELOPE_ESTOP
        return (f'emergency stop: {answer.message or ("done" if answer.success else "refused")}; '
                f"stimulator state {'ESTOP, output zero' if confirmed else 'not confirmed'}")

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
        """
        Start every node, in order; the stimulator driver once the emulated device's port exists.

        Started before it, the driver logs (rightly) that its port does not exist, and recovers
        on its next attempt: an error line on every normal start, which a user must not learn to
        ignore.
        """
        ports: List[pathlib.Path] = []
        for spec in self.specs:
            if spec.executable == 'stimulator':
                for port in ports:
                    self._wait_for_port(port)
            log = self.log_dir / f'{spec.executable}.log'
            self.processes.append(NodeProcess(spec.package, spec.executable, self.env,
                                              ros_args=spec.ros_args(), log_path=str(log)))
            if spec.executable == 'stimulator_emulator':
                ports.append(pathlib.Path(str(spec.params['link'])))

    def _wait_for_port(self, port: pathlib.Path) -> None:
        """Wait until the emulated device has made ``port``; raise if it exits or never does."""
        deadline = time.monotonic() + EMULATOR_PORT_TIMEOUT_S
        while not port.exists():
            self.check()
            if time.monotonic() > deadline:
                raise SessionError(f'the emulated stimulator made no port {port} within '
                                   f'{EMULATOR_PORT_TIMEOUT_S:g} s; see '
                                   f'{self.log_dir / "stimulator_emulator.log"}')
            time.sleep(0.02)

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


def positive_seconds(text: str) -> float:
    """Parse a duration in seconds that must be finite and above zero (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number of seconds") from None
    if not 0.0 < value < float('inf'):
        raise argparse.ArgumentTypeError(f'{text} s: must be a finite duration above zero')
    return value


def non_negative_int(text: str) -> int:
    """Parse an integer of at least zero (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'{value}: must be zero or more')
    return value


def parse_args(argv: Optional[List[str]]) -> argparse.Namespace:
    """Parse and check the command line (argparse exits with status 2 on a bad value)."""
    parser = argparse.ArgumentParser(prog='./fes session', description=__doc__.split('\n\n')[0])
    parser.add_argument('--patient', default='p1_paper002_female',
                        help='patient profile: a name in config/patients or a YAML path '
                             '(default: %(default)s)')
    parser.add_argument('--sit-down', default='onzoff', choices=('open_loop', 'onoff', 'onzoff'),
                        help='sit-down controller (default: %(default)s)')
    parser.add_argument('--standing', default='pid', choices=('pid', 'kec'),
                        help='standing controller (default: %(default)s)')
    parser.add_argument('--protocol', default='sciencemode2',
                        choices=PROTOCOLS)
    parser.add_argument('--stand-up-at-s', type=positive_seconds, default=STAND_UP_AT_S,
                        help='simulated time of the stand-up request, s (the same time gives '
                        'the same session)')
    parser.add_argument('--stand-s', type=positive_seconds, default=10.0,
                        help='seconds of standing between stand-up and sit-down')
    parser.add_argument('--seed', type=non_negative_int, default=0)
    parser.add_argument('--name', default='', help='session name (default: timestamped)')
    parser.add_argument('--bags-dir', type=pathlib.Path, default=pathlib.Path('bags'))
    parser.add_argument('--plots-dir', type=pathlib.Path, default=None,
                        help='where the figures go (default: out/session_<name>/)')
    parser.add_argument('--wall-timeout-s', type=positive_seconds, default=120.0,
                        help='give up on a step after this much wall time')
    parser.add_argument('--live-view', action='store_true',
                        help='serve the session to Foxglove over WebSocket on 127.0.0.1')
    parser.add_argument('--live-view-port', type=int, default=graph.LIVE_VIEW_PORT,
                        help='port of the live view (default: %(default)s)')
    args = parser.parse_args(argv)
    if args.name and ('/' in args.name or args.name.startswith('.')):
        parser.error(f"--name '{args.name}': a file name, without '/' or a leading '.'")
    return args


def graph_options(args: argparse.Namespace, name: str, link: str) -> graph.GraphOptions:
    """Return the graph of the session that ``args`` ask for."""
    return graph.GraphOptions(
        patient=args.patient, sit_down_strategy=args.sit_down, standing_strategy=args.standing,
        protocol=args.protocol, stimulator_link=link, bags_dir=args.bags_dir,
        session_name=name, seed=args.seed, live_view=args.live_view,
        live_view_port=args.live_view_port)


def check_port_free(port: int) -> None:
    """Raise SessionError if the live view could not listen on 127.0.0.1:``port``."""
    with socket.socket() as probe:
        # As the server binds (SO_REUSEADDR): a listener refuses the bind, the connections of
        # a previous session waiting in TIME_WAIT do not.
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(('127.0.0.1', port))
        except OSError as error:
            raise SessionError(f'live view: 127.0.0.1:{port} is not free ({error.strerror}); '
                               'choose another --live-view-port') from None


def watch_hint(domain: Union[UserDomain, DomainLease], options: graph.GraphOptions) -> str:
    """Return how to watch the session live from another terminal or from Foxglove."""
    chosen = 'your ROS_DOMAIN_ID' if isinstance(domain, UserDomain) else \
        'a free domain of its own (set ROS_DOMAIN_ID to choose it)'
    lines = [f'watch it live: ROS domain {domain.domain_id}, {chosen}:',
             f'  ROS_DOMAIN_ID={domain.domain_id} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST '
             f'FASTRTPS_DEFAULT_PROFILES_FILE={udp_loopback_profile()} ros2 topic echo /phase',
             '  (the profile keeps your tool off shared memory: a tool on it that is killed can '
             'stall the graph for a second)']
    if options.live_view:
        lines.append(f'  Foxglove: open a connection to ws://127.0.0.1:{options.live_view_port} '
                     f'and the layout {FOXGLOVE_LAYOUT}')
    else:
        lines.append('  Foxglove: add --live-view')
    return '\n'.join(lines)


class Outcome:
    """How a session ended: its recording (if any) and whether it ran to the end."""

    def __init__(self) -> None:
        self.bag: Optional[pathlib.Path] = None
        self.stood_up = False          # the stand-up was requested: the recording is a session
        self.completed = False         # seated again at the end (normally or after Ctrl-C)
        self.stopped_at_once = False   # a second Ctrl-C


def play_operator(operator: Operator, nodes: 'Graph', stand_up_at_s: float, stand_s: float,
                  outcome: Outcome) -> None:
    """
    Sit, stand up at ``stand_up_at_s``, stand ``stand_s`` seconds, sit down (simulated time).

    Both requests name the sample they apply at, so the same command line gives the same
    session: nothing depends on when this process, in wall time, sees the clock pass.
    """
    check = nodes.check
    operator.wait('the supervisor phase', lambda: operator.phase == Phase.SITTING, check)
    operator.wait('the stimulator link', lambda: operator.stimulator is not None and
                  operator.stimulator.device_state in (StimulatorState.DEVICE_READY,
                                                       StimulatorState.DEVICE_STIMULATING),
                  check)
    # Sit until the recorder records the loop (it subscribes as it discovers topics), so the
    # recording holds every sample and command from before the stand-up on.
    operator.wait('the recorder', lambda: operator.recording(RECORDED_BEFORE_START), check)
    if operator.sim_time_s > stand_up_at_s - START_MARGIN_S:
        raise SessionError(f'the graph came up at {operator.sim_time_s:.1f} s of simulated time, '
                           f'too late for --stand-up-at-s {stand_up_at_s:g}; give a later time')
    outcome.stood_up = True
    operator.request(RequestTransition.Request.STAND_UP, check, at_s=stand_up_at_s)
    operator.wait('standing', lambda: operator.phase == Phase.STANDING, check)
    sit_down_at_s = operator.phase_stamp_s + stand_s
    # The supervisor takes requests at most a minute ahead: a long stand is waited out first.
    operator.wait(f'{stand_s} s of standing',
                  lambda: operator.sim_time_s >= sit_down_at_s - SCHEDULE_AHEAD_S, check)
    operator.request(RequestTransition.Request.SIT_DOWN, check, at_s=sit_down_at_s)
    finish_seated(operator, nodes)
    asked = [(Phase.STANDING_UP, stand_up_at_s), (Phase.BUCKLE1, sit_down_at_s)]
    say(applied_as_asked(operator.transitions, asked))


def applied_as_asked(transitions: List[Tuple[float, int]],
                     asked: List[Tuple[int, float]]) -> str:
    """Say whether each requested phase began at the sample it was asked for."""
    parts, late = [], False
    for phase, at_s in asked:
        began = next((t for t, p in transitions if p == phase and t >= at_s - 1e-9), None)
        on_time = began is not None and began - at_s <= APPLIED_WITHIN_S
        late = late or not on_time
        parts.append(f'{phase_name(phase)} at t = '
                     f'{"never" if began is None else f"{began:.3f} s"} (asked {at_s:.3f} s)')
    verdict = ('as scheduled: the same command line repeats this session' if not late else
               'NOT as scheduled (a request came late): this session will not repeat exactly')
    return f'requests {verdict}; ' + ', '.join(parts)


def finish_seated(operator: Operator, nodes: 'Graph') -> None:
    """Wait until the patient is seated again, then one more second."""
    operator.wait('sitting', lambda: operator.phase == Phase.SITTING, nodes.check)
    operator.wait_sim(1.0, nodes.check)


def sit_down_after_ctrl_c(operator: Operator, nodes: 'Graph', outcome: Outcome) -> None:
    """
    After the first stop signal: sit the patient down if up, and finish seated.

    Seated with the stand-up asked for but not yet begun, SIT_DOWN cancels it (and had it just
    begun, sits the patient down again), so the graph is never stopped during a stand-up.
    """
    phase = operator.phase
    stand_up_pending = (phase == Phase.SITTING and
                        operator.pending == RequestTransition.Request.STAND_UP)
    if phase in STANDING_PHASES or phase == Phase.FAULT or stand_up_pending:
        phase = operator.request(RequestTransition.Request.SIT_DOWN, nodes.check).phase
    if phase in STANDING_PHASES or phase in SIT_DOWN_PHASES:
        finish_seated(operator, nodes)
    outcome.completed = operator.phase == Phase.SITTING


def run(args: argparse.Namespace, outcome: Optional[Outcome] = None) -> pathlib.Path:
    """Run one session; return the MCAP it recorded."""
    outcome = outcome or Outcome()
    name = args.name or time.strftime('session_%Y%m%d_%H%M%S')
    # Everything is checked before a node starts, a domain is leased or a file is written.
    check_options = graph_options(args, name, 'unused')
    try:
        graph.validate(check_options)
    except ValueError as error:
        raise SessionError(str(error)) from None
    if args.live_view:
        check_port_free(args.live_view_port)
    try:
        domain = session_domain(os.environ)
    except ValueError as error:
        raise SessionError(str(error)) from None
    work = pathlib.Path(tempfile.mkdtemp(prefix='fes_session_'))
    options = graph_options(args, name, str(work / 'stimulator'))
    env = session_environment(domain)
    say(f'fes session {name}: patient {args.patient}, sit-down {args.sit_down}, standing '
        f'{args.standing}, {args.protocol}, ROS domain {domain.domain_id}, logs in {work}')
    say(watch_hint(domain, options))
    nodes = Graph(graph.session_graph(options), env, work)
    # The recorder never overwrites: it picks a free name, so look for the file it adds.
    existing = set(args.bags_dir.glob(f'{name}*.mcap'))
    stop_signals = StopSignals()
    previous_handlers = {signum: signal.signal(signum, stop_signals)
                         for signum in stop_signals.SIGNALS}
    context = Context()
    rclpy.init(context=context, domain_id=domain.domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    operator = Operator(context, args.wall_timeout_s, stop_signals)
    started = time.monotonic()
    try:
        nodes.start()
        try:
            play_operator(operator, nodes, args.stand_up_at_s, args.stand_s, outcome)
            outcome.completed = True
        except SitDownRequested:
            sit_down_after_ctrl_c(operator, nodes, outcome)
    except StopRequested:
        outcome.stopped_at_once = True
        say(operator.emergency_stop())
    finally:
        wall_s = time.monotonic() - started
        operator.close()
        rclpy.try_shutdown(context=context)
        nodes.stop()
        domain.release()
        for signum, handler in previous_handlers.items():
            signal.signal(signum, handler)
        written = sorted(set(args.bags_dir.glob(f'{name}*.mcap')) - existing,
                         key=lambda path: path.stat().st_mtime)
        if not outcome.stood_up:
            # A start that never got to the stand-up recorded nothing worth keeping.
            for path in written:
                path.unlink()
            written = []
    if not written:
        if not outcome.stood_up:
            raise SessionError('ended before the stand-up; nothing was recorded')
        raise SessionError(f'the recorder wrote no {name}*.mcap in {args.bags_dir}; see '
                           f'{work}/recorder.log')
    outcome.bag = written[-1]
    say(f'session done in {wall_s:.1f} s of wall time; recorded {outcome.bag}')
    return outcome.bag


def main(argv: Optional[List[str]] = None) -> int:
    """Run the main job and print its summary."""
    default_to_localhost_discovery()
    args = parse_args(argv)
    outcome = Outcome()
    try:
        bag = run(args, outcome)
    except SessionError as error:
        say(f'fes session FAILED: {error}', sys.stderr)
        return EXIT_STOPPED if outcome.stopped_at_once else 1
    if outcome.stopped_at_once:
        say(f'stopped at once; the recording so far is {bag}')
        return EXIT_STOPPED
    try:
        plots = args.plots_dir or pathlib.Path('out') / bag.stem
        report = session_report.analyse(str(bag))
        say(session_report.format_summary(report))
        params = read_parameter_files(graph.GraphOptions().controller_params)
        for path in session_report.write_plots(report, plots, args.sit_down, params):
            say(f'  figure: {path}')
    except KeyboardInterrupt:
        say(f'\nsummary interrupted; the recording is {bag}', sys.stderr)
        return EXIT_STOPPED
    return 0


if __name__ == '__main__':
    sys.exit(main())
