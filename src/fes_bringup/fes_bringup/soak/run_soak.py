"""
``./fes bench soak``: the whole graph in real time for a long session, under injected faults.

Starts the graph of ``fes_bringup.graph`` in real-time mode (plant on wall time, the goniometer
read over a serial pty from the ``board_emulator`` so that the board can be unplugged), plays a
patient's operator repeating sit-stand-sit cycles, and injects on a schedule
(``soak.schedule``): corrupted replies and dropped acks from the emulated stimulator, the
goniometer board unplugged and back, the controller killed and restarted, an emergency stop and
re-arm. Throughout, ``soak.safety`` checks every delivery of the device and RSS is sampled per
node; at the end the MCAP is checked for gaps and lost messages. Prints the soak report; exit 1
if any safety rule broke, a fault was not survived, a node's memory grew without bound or the
recording has an unexcused gap.
"""

import argparse
from dataclasses import dataclass, field
import pathlib
import signal
import sys
import tempfile
import time
from typing import Dict, List, Optional, Set, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from fes_bringup import graph
from fes_bringup.session import Graph, Operator
from fes_bringup.soak.gaps import find_gaps, Gap, published_from_sequences, sequence_gaps
from fes_bringup.soak.gaps import unexcused
from fes_bringup.soak.memory import MemoryTrace, summary
from fes_bringup.soak.safety import EnvelopeTiming, SafetyChecker
from fes_bringup.soak.schedule import FAULT_KINDS, fault_schedule, ScheduledFault
from fes_bringup.timing.proc_stats import rss_bytes
from fes_common.contract import phase_name
from fes_common.domains import DomainLease, isolated_ros_environment
from fes_common.parameter_files import load_yaml
from fes_common.processes import NodeProcess
from fes_common.qos import COMMAND_QOS, deep_history
from fes_common.ros_env import default_to_localhost_discovery
from fes_msgs.msg import Phase, StimulationCommand, StimulationPulses, StimulatorState
from fes_msgs.srv import RequestTransition
from fes_recording.bag_reader import iter_decoded, read_channels, TopicInfo
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.context import Context
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from std_srvs.srv import Trigger
import yaml

UNPLUG_S = 1.0                # how long the goniometer board stays unplugged
LINK_FAULT_S = 0.6            # corrupted replies / dropped acks for this long (3 acks in a row)
# Dead for the envelope's whole silence handling (0.1 s timeout, 0.5 s hold, 2 s ramp-down,
# config/stimulator/channels.yaml) and more than the 1 s after which the stimulator accepts a
# restarted source.
CONTROLLER_DEAD_S = 3.0
MAX_GAP_S = 0.25              # 25 periods of a 100 Hz stream
MEMORY_PERIOD_S = 2.0
# Sensor-data QoS is best effort: DDS may drop a sample under load, by contract, and a recorder
# cannot subscribe reliably to a best-effort publisher. Such topics pass when at least this share
# is recorded; gaps in reliable topics always fail. Chosen (one frame in a thousand).
BEST_EFFORT_MIN_SHARE = 0.999
STAND_UP_GIVE_UP_S = 10.0     # the operator abandons a stand-up that has not come up by then
RETRY_S = 0.5                 # the operator's retry period of re-arm and reset
# Faults that show most while stimulating: the controller dying (hold, then ramp instead of a
# cut) and the e-stop (output to zero). Injected in these phases if one comes within the wait.
PREFERRED_PHASES = {'controller_restart': (Phase.STANDING_UP, Phase.STANDING),
                    'estop': (Phase.STANDING_UP, Phase.STANDING)}
PREFERENCE_WAIT_S = 10.0
# --tolerant-timing: on a shared 2-core machine under load (CI, parallel test runs) Python nodes
# stall for a few hundred ms, which the production timeouts (0.1 s knee staleness, 0.2 s ack)
# rightly treat as faults. The soak's subject is the fault machinery, so these make the
# spurious faults rarer; the safety rules checked are unchanged. Chosen values.
TOLERANT_TIMING = {
    'supervisor': {'sensor_timeout_s': 0.5},
    'goniometer': {'health.stale_timeout_s': 0.5},
    'stimulator': {'link.ack_timeout_s': 0.6},
}
LATCHED = (StimulatorState.ENVELOPE_FAULT, StimulatorState.ENVELOPE_ESTOP,
           StimulatorState.ENVELOPE_DISARMED)


@dataclass
class FaultRecord:
    """One injected fault and what became of it."""

    at_s: float
    kind: str
    phase: str = ''
    effect: str = ''
    settle_s: float = 0.0        # recovery counts from here (the fault's own window is over)
    recovered_s: Optional[float] = None

    @property
    def survived(self) -> bool:
        """Return True if the graph came back to a cycle after the fault."""
        return self.recovered_s is not None


@dataclass
class SoakReport:
    """What the soak found."""

    duration_s: float
    cycles: int
    faults: List[FaultRecord]
    violations: list
    deliveries: int
    memory: Dict[str, MemoryTrace]
    warmup_s: float
    recorded: Dict[str, int] = field(default_factory=dict)
    published: Dict[str, int] = field(default_factory=dict)
    gaps: List[Gap] = field(default_factory=list)           # in reliable topics
    excused_gaps: int = 0
    excused_missing: Dict[str, int] = field(default_factory=dict)   # lost inside the windows
    best_effort_topics: Set[str] = field(default_factory=set)
    best_effort_gaps: List[Gap] = field(default_factory=list)
    claims_checked: int = 0
    device_resets: int = 0
    stalls: List[Gap] = field(default_factory=list)
    bag: str = ''
    phases_seen: Set[int] = field(default_factory=set)
    fault_entries: int = 0
    peak_pulse_width_us: float = 0.0

    @property
    def growing(self) -> List[str]:
        """Return the nodes whose memory grows without bound."""
        return [name for name, trace in self.memory.items()
                if trace.grows_without_bound(self.warmup_s)]

    def recorded_share(self, key: str) -> float:
        """
        Return the share of a topic's messages recorded, outside the injected fault windows.

        Messages lost inside a window are excused as its gaps are (a process started, a board
        unplugged); they count neither as published nor as lost.
        """
        published = self.published.get(key, 0) - self.excused_missing.get(key, 0)
        return self.recorded.get(key, 0) / published if published > 0 else 1.0

    @property
    def best_effort_short(self) -> List[str]:
        """Return the best-effort topics recorded below BEST_EFFORT_MIN_SHARE."""
        return [key for key in sorted(self.best_effort_topics)
                if self.recorded_share(key) < BEST_EFFORT_MIN_SHARE]

    @property
    def ok(self) -> bool:
        """Return True if every check passed."""
        return (not self.violations and all(f.survived for f in self.faults)
                and not self.growing and not self.gaps and not self.best_effort_short
                and not self.device_resets)

    def text(self) -> str:
        """Return the soak report."""
        lines = [f'soak report ({self.duration_s:.0f} s of the real-time graph, {self.bag})',
                 f'  cycles completed (sit-stand-sit): {self.cycles}; phases seen: '
                 f'{", ".join(phase_name(p) for p in sorted(self.phases_seen))}; peak '
                 f'delivered pulse width {self.peak_pulse_width_us:.0f} us',
                 f'  FAULT entries: {self.fault_entries} (injected faults and spurious ones: '
                 'late acks and stale samples when the machine stalls)',
                 f'  faults injected: {len(self.faults)}, survived: '
                 f'{sum(f.survived for f in self.faults)}']
        for fault in self.faults:
            back = (f'back in a cycle after {fault.recovered_s - fault.at_s:.1f} s'
                    if fault.survived else 'NOT SURVIVED')
            lines.append(f'    t = {fault.at_s:7.1f} s  {fault.kind:18s} in {fault.phase:11s} '
                         f'{back}{"; " + fault.effect if fault.effect else ""}')
        lines.append(f'  safety violations: {len(self.violations)} (over {self.deliveries} '
                     f'deliveries of the device and {self.claims_checked} zero claims of '
                     f'stim/state; none excused); device watchdog resets: {self.device_resets}')
        for violation in self.violations[:20]:
            lines.append(f'    t = {violation.t_s:.3f} {violation.rule}: {violation.detail}')
        lines.append(f'  memory per node (RSS after {self.warmup_s:.0f} s warm-up -> end):')
        lines += summary(self.memory, self.warmup_s)
        lines.append('  recorded messages against published (from the sequence counters):')
        for key in sorted(self.published):
            kind = 'best effort' if key in self.best_effort_topics else 'reliable'
            lines.append(f'    {key:34s} {self.recorded.get(key, 0):8d} / '
                         f'{self.published[key]:8d}  {kind}')
        lines.append(f'  recording gaps (published, not recorded), reliable topics: '
                     f'{len(self.gaps)} unexcused; all topics: {self.excused_gaps} inside '
                     'injected fault windows')
        for gap in self.gaps[:20]:
            lines.append(f'    {gap.topic} {gap.start_s:.2f} .. {gap.end_s:.2f} s')
        worst = min((self.recorded_share(k) for k in self.best_effort_topics), default=1.0)
        lines.append(f'  best-effort topics (sensor-data QoS, DDS may drop): '
                     f'{len(self.best_effort_gaps)} gaps outside fault windows, lowest share '
                     f'recorded outside them {100 * worst:.3f} % (pass: '
                     f'{100 * BEST_EFFORT_MIN_SHARE:.1f} %)')
        for gap in self.best_effort_gaps[:8]:
            lines.append(f'    {gap.topic} {gap.start_s:.2f} .. {gap.end_s:.2f} s')
        longest = max((g.length_s for g in self.stalls), default=0.0)
        lines.append(f'  joint_states stalls > {MAX_GAP_S} s (publisher paused, not a recording '
                     f'gap): {len(self.stalls)}, longest {longest:.2f} s')
        lines.append(f'  verdict: {"PASS" if self.ok else "FAIL"}')
        return '\n'.join(lines)


def soak_graph(work: pathlib.Path, name: str, bags_dir: pathlib.Path,
               tolerant: bool = False) -> Tuple[List[graph.NodeSpec], str]:
    """
    Return the real-time session graph with the goniometer on a serial pty, and its link.

    ``tolerant`` appends TOLERANT_TIMING as the last parameter file of the nodes it names (a
    later file wins over earlier ones for the same node).
    """
    overrides = work / 'tolerant_timing.yaml'
    if tolerant:
        overrides.write_text(yaml.safe_dump(
            {node: {'ros__parameters': values} for node, values in TOLERANT_TIMING.items()}))
    options = graph.GraphOptions(lockstep=False, stimulator_link=str(work / 'stimulator'),
                                 bags_dir=bags_dir, session_name=name)
    specs = graph.session_graph(options)
    link = str(work / 'goniometer_board')
    for spec in specs:
        if spec.executable == 'goniometer':
            spec.params.update({'source': 'serial', 'port': link})
        if tolerant and spec.executable in TOLERANT_TIMING:
            spec.params_files.append(overrides)
    board = graph.NodeSpec('fes_sensors', 'board_emulator',
                           params={'board': 'goniometer', 'link': link,
                                   'unplug_duration_s': UNPLUG_S})
    # Right after the plant, before the goniometer opens the link.
    specs.insert(1, board)
    return specs, link


def channel_limits() -> Tuple[List[float], List[float], EnvelopeTiming]:
    """Return the patient limits and the silence timing the stimulator runs with."""
    config = load_yaml(graph.stimulator_channels_file().read_text())
    params = config['stimulator']['ros__parameters']
    timeout = params['timeout']
    return (params['max_pulse_width_us'], params['max_current_ma'],
            EnvelopeTiming(timeout['command_timeout_s'], timeout['hold_s'],
                           timeout['ramp_down_s']))


def bool_parameter(name: str, value: bool) -> Parameter:
    """Return a bool rcl_interfaces/Parameter."""
    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_BOOL,
                                                     bool_value=value))


class SoakOperator(Operator):
    """The session's operator, printing phases at soak time (real time has no /clock)."""

    def __init__(self, context: Context, wall_timeout_s: float) -> None:
        self.t0 = time.monotonic()
        self.phases_seen: Set[int] = set()
        self.fault_entries = 0
        super().__init__(context, wall_timeout_s)

    def _on_phase(self, msg: Phase) -> None:
        self.phases_seen.add(msg.phase)
        if msg.phase == Phase.FAULT and self.phase != Phase.FAULT:
            self.fault_entries += 1
        if msg.phase != self.phase:
            print(f'  t = {time.monotonic() - self.t0:7.1f} s  phase '
                  f'{phase_name(msg.phase)} ({msg.reason})', flush=True)
        self.phase = msg.phase


class Soak:
    """The operator, the fault injector and the monitors of one soak run."""

    def __init__(self, args: argparse.Namespace, context: Context, nodes: Graph,
                 env: Dict[str, str], work: pathlib.Path) -> None:
        self.args = args
        self.nodes = nodes
        self.env = env
        self.work = work
        self.operator = SoakOperator(context, args.wall_timeout_s)
        node = self.operator.node
        limits_us, limits_ma, timing = channel_limits()
        self.safety = SafetyChecker(limits_us, limits_ma, timing)
        # The soak's time base, set once when the graph is up (run); the monitors start then.
        self.wall0 = time.time()
        self.t0 = time.monotonic()
        self.device_resets = 0
        self.triggers = {name: node.create_client(Trigger, name) for name in (
            'emergency_stop', 'stimulator/rearm', '/board_emulator/unplug')}
        self.set_emulator = node.create_client(SetParameters,
                                               '/stimulator_emulator/set_parameters')
        self.schedule: List[ScheduledFault] = fault_schedule(
            args.duration, args.first_fault_s, args.fault_every_s, args.faults)
        self.faults: List[FaultRecord] = []
        self.active: Optional[FaultRecord] = None
        self.pending: List[Tuple[float, str]] = []     # (at, action) follow-ups of a fault
        self.windows: List[Tuple[float, float]] = []   # injected windows, soak time
        self.futures: List[Tuple[str, Future]] = []
        self.cycles = 0
        self.stage = 'sitting'
        self.stage_t = 0.0
        self.last_retry = 0.0
        self.controller_dead_since: Optional[float] = None
        self.memory: Dict[str, MemoryTrace] = {}
        self.last_memory = -MEMORY_PERIOD_S
        self.restarts = 0

    # --- time and monitors --------------------------------------------------------------

    def _start_monitors(self) -> None:
        """
        Subscribe the monitors, once the time base is set.

        Every time they store is soak time: a message taken before the base was set would be
        placed seconds away from the ones after it (a zero state of the seated start judged
        against the deliveries of the first stand-up). Deep queues: a monitor that lags on a
        loaded machine must not lose the deliveries (a lost zero would look like a false claim)
        nor the states it judges.
        """
        node = self.operator.node
        node.create_subscription(StimulationPulses, 'stim/delivered', self._on_delivered,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        node.create_subscription(StimulationCommand, 'stim/command', self._on_command,
                                 deep_history(COMMAND_QOS))
        node.create_subscription(StimulatorState, 'stim/state', self._on_stimulator_state,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def now(self) -> float:
        """Return the soak time, s."""
        return time.monotonic() - self.t0

    def _soak_time(self, wall_s: float) -> float:
        return wall_s - self.wall0

    def _on_delivered(self, msg: StimulationPulses) -> None:
        t = self._soak_time(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        self.safety.delivered(t, list(msg.pulse_width_us), list(msg.current_ma))

    def _on_stimulator_state(self, msg: StimulatorState) -> None:
        self.safety.stimulator_state(
            self._soak_time(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9),
            list(msg.pulse_width_us), msg.output_confirmed)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'stimulator_emulator':
                values = {v.key: v.value for v in status.values}
                self.device_resets = int(values.get('watchdog_resets', self.device_resets))

    def _on_command(self, msg: StimulationCommand) -> None:
        stamp = self._soak_time(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
        if self.controller_dead_since is None:
            self.safety.command(stamp, list(msg.pulse_width_us))
        elif stamp <= self.controller_dead_since:
            # Stamped with a sample from before the kill: the dead process's, still in flight.
            self.safety.dead_command(stamp, list(msg.pulse_width_us))
        # The first command once the new process runs (the dead one's are all older).
        if self.controller_dead_since is not None and \
                not any(action == 'restart controller' for _, action in self.pending):
            self.windows.append((self.controller_dead_since, self.now() + 0.5))
            self.controller_dead_since = None

    def sample_memory(self) -> None:
        """Sample every node's RSS every MEMORY_PERIOD_S."""
        now = self.now()
        if now - self.last_memory < MEMORY_PERIOD_S:
            return
        self.last_memory = now
        for spec, process in zip(self.nodes.specs, self.nodes.processes):
            key = spec.executable if spec.executable != 'controller' or not self.restarts \
                else f'controller (restart {self.restarts})'
            self.memory.setdefault(key, MemoryTrace(key)).add(now, rss_bytes(process.process.pid))

    def check_nodes(self) -> None:
        """Raise if a node died, except the controller while it is being restarted."""
        for spec, process in zip(self.nodes.specs, self.nodes.processes):
            if spec.executable == 'controller' and self.controller_dead_since is not None:
                continue
            code = process.process.poll()
            if code is not None:
                raise RuntimeError(f'node {spec.executable} exited with code {code}; see '
                                   f'{self.work / (spec.executable + ".log")}')

    # --- operator -----------------------------------------------------------------------

    def call(self, what: str, future: Future) -> None:
        """Keep a service call's future to log its answer."""
        self.futures.append((what, future))

    def _answers(self) -> None:
        for what, future in list(self.futures):
            if not future.done():
                continue
            self.futures.remove((what, future))
            result = future.result()
            accepted = getattr(result, 'accepted', getattr(result, 'success', True))
            if what == 'rearm' and accepted:
                self.safety.rearmed(self.now())
                if self.active is not None and self.active.kind == 'estop':
                    self.active.settle_s = self.now()
            if what == 'reset' and not accepted and 'SIT_DOWN' in result.message:
                self.request(RequestTransition.Request.SIT_DOWN, 'sit down (recovery)')
            elif not accepted and self.args.verbose:
                print(f'  t = {self.now():7.1f} s  {what} refused: '
                      f'{getattr(result, "message", "")}', flush=True)

    def request(self, kind: int, what: str) -> None:
        """Ask the supervisor for a transition (asynchronously)."""
        if self.operator.client.service_is_ready():
            self.call(what, self.operator.client.call_async(
                RequestTransition.Request(request=kind)))

    def trigger(self, name: str, what: str) -> Optional[Future]:
        """Call a std_srvs/Trigger service (asynchronously)."""
        client = self.triggers[name]
        if not client.service_is_ready():
            return None
        future = client.call_async(Trigger.Request())
        self.call(what, future)
        return future

    def stimulator_ready(self) -> bool:
        """Return True when the stimulator is up and armed with nothing latched."""
        state = self.operator.stimulator
        return state is not None and state.armed and state.envelope_state not in LATCHED \
            and state.device_state in (StimulatorState.DEVICE_READY,
                                       StimulatorState.DEVICE_STIMULATING)

    def drive_cycles(self) -> None:
        """Sit, stand up, stand, sit down, again; recover from FAULT and ESTOP."""
        now = self.now()
        phase = self.operator.phase
        if phase in (Phase.FAULT, Phase.ESTOP) or (phase == Phase.SITTING
                                                   and not self.stimulator_ready()):
            self.stage = 'recovering'
            if now - self.last_retry >= RETRY_S:
                self.last_retry = now
                self.recover(phase)
            return
        if phase == Phase.STANDING or phase == Phase.SITTING:
            self._recovered()   # ready again (SITTING with the stimulator armed, or STANDING)
        if phase == Phase.SITTING:
            if self.stage == 'sitting_down' or self.stage == 'recovering':
                if self.stage == 'sitting_down':
                    self.cycles += 1
                self.stage, self.stage_t = 'sitting', now
                self._recovered()
            elif self.stage == 'sitting' and now - self.stage_t >= self.args.sit_s \
                    and now - self.last_retry >= RETRY_S:
                self.last_retry = now
                self.request(RequestTransition.Request.STAND_UP, 'stand up')
        elif phase == Phase.STANDING:
            if self.stage != 'standing':
                self.stage, self.stage_t = 'standing', now
                self._recovered()
            elif now - self.stage_t >= self.args.stand_s and now - self.last_retry >= RETRY_S:
                self.last_retry = now
                self.request(RequestTransition.Request.SIT_DOWN, 'sit down')
        elif phase in (Phase.BUCKLE1, Phase.BUCKLE2, Phase.SIT_DOWN):
            self.stage = 'sitting_down'
        elif phase == Phase.STANDING_UP:
            if self.stage != 'standing_up':
                self.stage, self.stage_t = 'standing_up', now
            elif now - self.stage_t >= STAND_UP_GIVE_UP_S and now - self.last_retry >= RETRY_S:
                # The operator's call when the patient does not come up: sit down again.
                self.last_retry = now
                self.request(RequestTransition.Request.SIT_DOWN, 'sit down (no stand-up)')

    def recover(self, phase: Optional[int]) -> None:
        """Re-arm the stimulator, then reset the supervisor (SIT_DOWN first if it asks)."""
        state = self.operator.stimulator
        if state is None:
            return
        if not state.armed or state.envelope_state in LATCHED:
            self.trigger('stimulator/rearm', 'rearm')
        elif phase in (Phase.FAULT, Phase.ESTOP):
            self.request(RequestTransition.Request.RESET, 'reset')

    def _recovered(self) -> None:
        fault = self.active
        if fault is None or self.pending or self.now() < fault.settle_s:
            return
        if fault.kind == 'controller_restart' and self.controller_dead_since is not None:
            return
        fault.recovered_s = self.now()
        self.active = None

    # --- faults -------------------------------------------------------------------------

    def inject(self) -> None:
        """Start the next scheduled fault when it is due and the previous one is over."""
        now = self.now()
        for at, action in list(self.pending):
            if now >= at:
                self.pending.remove((at, action))
                self._follow_up(action)
        if self.active is not None:
            if now - self.active.at_s > self.args.recover_timeout_s:
                self.active.effect += '; gave up waiting for recovery'
                if self.active.kind == 'controller_restart':
                    self.active.effect += f' ({self._controller_view()})'
                self.active = None
            return
        if not self.schedule or now < self.schedule[0].at_s \
                or self.operator.phase in (Phase.FAULT, Phase.ESTOP, None):
            return
        preferred = PREFERRED_PHASES.get(self.schedule[0].kind)
        if preferred and self.operator.phase not in preferred \
                and now < self.schedule[0].at_s + PREFERENCE_WAIT_S:
            return
        scheduled = self.schedule.pop(0)
        fault = FaultRecord(now, scheduled.kind,
                            phase_name(self.operator.phase))
        self.faults.append(fault)
        self.active = fault
        fault.settle_s = now + 0.5
        print(f'  t = {now:7.1f} s  inject {fault.kind} (phase {fault.phase})', flush=True)
        if fault.kind in ('corrupt_replies', 'drop_acks'):
            self._set_emulator(f'fault.{fault.kind}', True)
            self.pending.append((now + LINK_FAULT_S, f'clear {fault.kind}'))
        elif fault.kind == 'sensor_unplug':
            if self.trigger('/board_emulator/unplug', 'unplug') is None:
                fault.effect = 'unplug service not ready'
            self.windows.append((now, now + UNPLUG_S + 3.0))
            fault.settle_s = now + UNPLUG_S + 1.0
        elif fault.kind == 'controller_restart':
            self._kill_controller(now)
            self.pending.append((now + CONTROLLER_DEAD_S, 'restart controller'))
        elif fault.kind == 'estop':
            self.safety.emergency_stop(now)
            fault.settle_s = float('inf')    # until the re-arm succeeds
            if self.trigger('emergency_stop', 'emergency stop') is None:
                fault.effect = 'emergency_stop service not ready'

    def _set_emulator(self, name: str, value: bool) -> None:
        if self.set_emulator.service_is_ready():
            self.call(f'set {name}', self.set_emulator.call_async(
                SetParameters.Request(parameters=[bool_parameter(name, value)])))

    def _controller_view(self) -> str:
        """Say what the graph shows of the restarted controller (to tell a hang from discovery)."""
        process = self.nodes.processes[self._controller_index()].process
        node = self.operator.node
        seen = 'controller' in node.get_node_names()
        return (f'process {"running" if process.poll() is None else "exited"}, node '
                f'{"discovered" if seen else "not discovered"}, stim/command publishers '
                f'{node.count_publishers("stim/command")}, phase publishers '
                f'{node.count_publishers("phase")}')

    def _controller_index(self) -> int:
        return [spec.executable for spec in self.nodes.specs].index('controller')

    def _kill_controller(self, now: float) -> None:
        process = self.nodes.processes[self._controller_index()]
        self.controller_dead_since = now
        self.safety.controller_stopped(now)
        process.process.send_signal(signal.SIGKILL)   # a crash, not a clean shutdown
        process.stop()

    def _follow_up(self, action: str) -> None:
        if action.startswith('clear '):
            self._set_emulator(f'fault.{action.split()[1]}', False)
        elif action == 'restart controller':
            index = self._controller_index()
            spec = self.nodes.specs[index]
            self.restarts += 1
            # The silence rules hold until the new process may command (its commands start from
            # its own levels, which the envelope bounds only when they rise).
            self.safety.controller_back(self.now())
            log = self.work / f'controller_{self.restarts}.log'
            self.nodes.processes[index] = NodeProcess(spec.package, spec.executable, self.env,
                                                      ros_args=spec.ros_args(),
                                                      log_path=str(log))

    def effects(self) -> None:
        """Note what a link fault did to the stimulator."""
        state = self.operator.stimulator
        if self.active is not None and state is not None and state.fault \
                and not self.active.effect:
            self.active.effect = f'stimulator: {state.fault}'

    # --- main loop ----------------------------------------------------------------------

    def run(self) -> None:
        """Run the soak for ``args.duration`` seconds after the graph is up."""
        check = self.nodes.check
        # A start-up fault (late acks on a loaded machine) is recovered from like any other.
        self.operator.wait('the supervisor phase', lambda: self.operator.phase is not None,
                           check)
        self.operator.wait('the stimulator state', lambda: self.operator.stimulator is not None,
                           check)
        self.t0 = self.operator.t0 = time.monotonic()
        self.wall0 = time.time()
        self._start_monitors()
        self.stage_t = 0.0
        # Every scheduled fault is injected, even one a recovery has pushed past the duration.
        while self.now() < self.args.duration or self.active is not None or self.schedule:
            self.operator.executor.spin_once(timeout_sec=0.01)
            self.check_nodes()
            self.sample_memory()
            self._answers()
            self.safety.check_deadlines(self.now())
            self.inject()
            self.effects()
            self.drive_cycles()
            if self.now() > self.args.duration + self.args.recover_timeout_s:
                break


def best_effort(channels: Dict[str, TopicInfo], key: str) -> bool:
    """Return True if a recorded topic was offered best effort (its channel's QoS metadata)."""
    info = channels.get('/' + key.split(' ')[0])
    if info is None:
        return False
    offered = load_yaml(info.metadata.get('offered_qos_profiles', '')) or []
    return any(profile.get('reliability') == 'best_effort' for profile in offered)


def analyse_bag(bag: pathlib.Path, t0_wall_s: float, windows: List[Tuple[float, float]],
                report: SoakReport) -> None:
    """Count recorded against published messages, find recording gaps and stream stalls."""
    stamps: List[float] = []
    sequenced: Dict[str, List[Tuple[float, int]]] = {}
    topics = ['/joint_states', '/stim/command'] + [f'/plant/raw/{b}' for b in graph.SENSOR_BOARDS]
    for topic, log_time_ns, msg in iter_decoded(str(bag), topics):
        name = topic.lstrip('/')
        t = log_time_ns * 1e-9 - t0_wall_s
        if name == 'joint_states':
            stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - t0_wall_s)
            continue
        key = f'stim/command ({msg.source})' if name == 'stim/command' else name
        sequenced.setdefault(key, []).append((t, msg.sequence))
    report.recorded = {key: len(items) for key, items in sequenced.items()}
    report.published = published_from_sequences(
        (key, sequence) for key, items in sequenced.items() for _, sequence in items)
    missing: List[Gap] = []
    for key, items in sequenced.items():
        missing += sequence_gaps(key, items)
    outside = unexcused(missing, windows)
    report.excused_gaps = len(missing) - len(outside)
    for gap in missing:
        if gap not in outside:
            report.excused_missing[gap.topic] = report.excused_missing.get(gap.topic, 0) + \
                gap.missing
    channels = read_channels(str(bag))
    report.best_effort_topics = {key for key in sequenced if best_effort(channels, key)}
    report.gaps = [g for g in outside if g.topic not in report.best_effort_topics]
    report.best_effort_gaps = [g for g in outside if g.topic in report.best_effort_topics]
    report.stalls = find_gaps('joint_states', [t for t in stamps if t >= 0.0], MAX_GAP_S)


def parse_args(argv: Optional[List[str]]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='./fes bench soak', description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=1800.0,
                        help='soak length, s of wall time (default: %(default)s)')
    parser.add_argument('--first-fault-s', type=float, default=20.0)
    parser.add_argument('--fault-every-s', type=float, default=60.0)
    parser.add_argument('--faults', nargs='+', default=list(FAULT_KINDS), choices=FAULT_KINDS,
                        help='fault kinds to rotate through (default: all, the e-stop last)')
    parser.add_argument('--sit-s', type=float, default=2.0, help='seated pause per cycle, s')
    parser.add_argument('--stand-s', type=float, default=5.0, help='standing per cycle, s')
    parser.add_argument('--bags-dir', type=pathlib.Path, default=None,
                        help='where the MCAP goes (default: a temporary directory)')
    parser.add_argument('--recover-timeout-s', type=float, default=60.0,
                        help='a fault not recovered from within this is not survived')
    parser.add_argument('--tolerant-timing', action='store_true',
                        help='longer staleness and ack timeouts, for a loaded shared machine '
                        "(TOLERANT_TIMING); default: the config files' values")
    parser.add_argument('--wall-timeout-s', type=float, default=120.0)
    parser.add_argument('--verbose', action='store_true', help='print refused requests')
    return parser.parse_args(argv)


def run(args: argparse.Namespace) -> SoakReport:
    """Run one soak; return its report."""
    work = pathlib.Path(tempfile.mkdtemp(prefix='fes_soak_'))
    bags_dir = args.bags_dir or work / 'bags'
    name = time.strftime('soak_%Y%m%d_%H%M%S')
    specs, _ = soak_graph(work, name, bags_dir, args.tolerant_timing)
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    print(f'fes soak {name}: {args.duration:.0f} s, ROS domain {lease.domain_id}, logs in {work}',
          flush=True)
    nodes = Graph(specs, env, work)
    context = Context()
    # Ctrl-C stops the soak where it is, with the report of what ran (rclpy's own handler would
    # shut the context down under the running loop).
    rclpy.init(context=context, domain_id=lease.domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    soak = None
    try:
        nodes.start()
        soak = Soak(args, context, nodes, env, work)
        try:
            soak.run()
        except KeyboardInterrupt:
            print(f'  Ctrl-C at t = {soak.now():.1f} s: the soak stops here', flush=True)
        soak.safety.finish()
    finally:
        if soak is not None:
            soak.operator.close()
        rclpy.try_shutdown(context=context)
        nodes.stop()
        lease.release()
    report = SoakReport(soak.now(), soak.cycles, soak.faults, soak.safety.violations,
                        soak.safety.deliveries, soak.memory, warmup_s=min(10.0, args.duration / 4),
                        phases_seen=soak.operator.phases_seen,
                        fault_entries=soak.operator.fault_entries,
                        peak_pulse_width_us=soak.safety.peak_pulse_width_us,
                        claims_checked=soak.safety.claims_checked,
                        device_resets=soak.device_resets)
    bags = sorted(bags_dir.glob(f'{name}*.mcap'))
    if bags:
        report.bag = str(bags[-1])
        analyse_bag(bags[-1], soak.wall0, soak.windows, report)
    else:
        report.gaps.append(Gap('(no recording)', 0.0, report.duration_s))
    # Kept beside the node logs, so a failed run can be read with what the nodes said.
    (work / 'soak_report.txt').write_text(report.text() + '\n')
    return report


def main(argv: Optional[List[str]] = None) -> int:
    """Run the soak and print its report."""
    default_to_localhost_discovery()
    report = run(parse_args(argv))
    print(report.text())
    return 0 if report.ok else 1


if __name__ == '__main__':
    sys.exit(main())
