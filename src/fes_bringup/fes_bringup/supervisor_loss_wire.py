"""
The supervisor SIGKILLed in each phase, judged on the wire: what the emulated device delivered.

``./fes bench supervisor_loss_wire [--repeats 3]`` and
``fes_bringup/test/test_supervisor_lost_wire.py`` run the same graph: the real controller and
supervisor executables, the stimulator driver (the installed channel map and limits, its device
I/O process) on a pseudo-terminal to the emulated RehaStim 2, which publishes what it delivered
on ``stim/delivered``. A probe node plays the goniometer (joint_states at 100 Hz of wall time)
and the operator (``supervisor/request``), and records, with their arrival times on the system
clock (the emulator stamps its deliveries on it too): the deliveries, stim/state, stim/command
and the ERROR statuses of the controller and the stimulator on /diagnostics.

Each loss SIGKILLs the supervisor in one phase of a different reaction (docs/contracts.md, "A
lost supervisor") and starts a new one at once (it says SITTING); first it is stopped (SIGTERM)
while standing, which leaves the graph at once, so the new supervisor is alone at once:
- STANDING: the levels in force held open-loop ``supervisor_lost_hold_s``, then ramped to zero
  over ``fallback_ramp_down_s``, never above the level before the kill;
- BUCKLE2 (a sit-down phase; ONZOFF in its ZONE, quadriceps 160 us): ramped to zero;
- SITTING: zero, and nothing new: the new supervisor is asked to stand up while the dead one is
  still in the graph, and nothing is delivered.
DDS keeps a SIGKILLed process's endpoints for about 20 s (Fast DDS's participant lease): until
then the stimulator and the controller see two phase publishers (contested: only FAULT and ESTOP
are followed), so before the next stand-up the run waits until the ghost is gone and the new
supervisor is followed by both (``wait_sole``). That wait is most of a run's wall time; a SIGSTOP
would leave no ghost but is a stall, not a kill, and test_supervisor_lost.py covers it at the
controller. ``judge`` turns a loss and the deliveries into the list of what broke the documented
reaction (empty: none). The bench prints the alarm latencies (controller's ERROR on /diagnostics,
stimulator's ``supervisor_alive`` false on stim/state) per phase, median and max, against 0.5 s.
"""

import argparse
import dataclasses
import json
import os
import pathlib
import shutil
import signal
import statistics
import tempfile
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple
import xml.etree.ElementTree as ElementTree

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from fes_bringup.graph import EMULATOR_ACK_TIMEOUT_S, GraphOptions, NodeSpec, stimulator_node
from fes_bringup.graph import stimulator_channels_file
from fes_common.config import config_path
from fes_common.contract import PHASE_LIVELINESS_LEASE_S
from fes_common.domains import DomainLease, isolated_ros_environment
from fes_common.host import describe_machine
from fes_common.parameter_files import load_yaml
from fes_common.processes import NodeProcess, stop_all
from fes_common.qos import COMMAND_QOS, deep_history, DELIVERY_QOS, LATCHED_QOS
from fes_common.ros_env import default_to_localhost_discovery, PROFILES_NAMESPACE
from fes_common.ros_env import PROFILES_VARIABLES, udp_loopback_profile
from fes_common.spinning import SpinningExecutor, wait_for
from fes_control.bench_supervisor_loss import KneeProbe, PARAMETERS, RAMP_S
from fes_control.controllers.phases import BUCKLE2, NAMES, SITTING, STANDING
from fes_msgs.msg import StimulationCommand, StimulationPulses, StimulatorState
from fes_msgs.srv import RequestTransition
import rclpy
from rclpy.context import Context

TIMEOUT_S = 30.0
GHOST_TIMEOUT_S = 60.0      # DDS drops a SIGKILLed participant after about 20 s
# After a SITTING kill, how long a stand-up asked of the new supervisor is watched for output
# while the dead one is still in the graph (a followed request lights the output within a
# control period or two).
NOTHING_NEW_WATCH_S = 1.0
ALARM_GOAL_S = 0.5          # docs/contracts.md: the alarm within 0.5 s of wall time
STAND_KNEE_DEG = 5.0        # the PID's setpoint: a steady standing output before the kill
ZONE = (45.0, 85.0)         # knee deg, deg/s: ONZOFF's ZONE in BUCKLE2 (quadriceps 160 us)
# Judging. A delivery is stamped when the emulated device executed it; the alarms by their
# arrival at the probe. SLACK_S covers the stimulator's path (one packet per command, the
# device's answer) and the alarm's way to the probe on a loaded machine (0.3 s was once 6 ms
# short at the end of a ramp); TOLERANCE the integer output.
SLACK_S = 0.5
END_SLACK_S = 1.0
TOLERANCE = 1.0
# The stimulator: the installed channel map and limits, with allowances for a loaded 2-core
# machine (as the session and the stimulator's graph tests give the emulated device): a command
# may be 0.5 s old, and the stimulator's own silence reaction (hold, ramp) starts only after
# 0.3 s without an accepted command, so that it does not shape what is judged here.
STIMULATOR_OVERRIDES = {'link.ack_timeout_s': EMULATOR_ACK_TIMEOUT_S, 'command_max_age_s': 0.5,
                        'timeout.command_timeout_s': 0.3}
# The controller and supervisor: bench_supervisor_loss's short timings, but a hold of 8 s, so that
# a supervisor restarted after a stop is alive and alone within it (seen by the stimulator 1.1 to
# 4.1 s after the stop at load averages 5 to 25): the stimulator must not follow its SITTING, nor
# refuse the controller's hold, while the pattern is held.
HOLD_S = 8.0
ROS_ARGS = [item for name, value in {**PARAMETERS, 'controller:supervisor_lost_hold_s': HOLD_S}
            .items() for item in ('-p', f'{name}:={value}')]
HOLD, RAMP, ZERO = 'hold', 'ramp', 'zero'
EXCUSED = 'EXCUSED (the device I/O process lowered the output on its own): '
REJECTIONS_EXCUSED = 10     # stale commands on a loaded machine; a refused hold is ~100 a second
REACTION_OF = {STANDING: HOLD, BUCKLE2: RAMP, SITTING: ZERO}


def stamp_s(msg: object) -> float:
    """Return a message's header stamp in seconds."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


@dataclasses.dataclass
class Loss:
    """One SIGKILL of the supervisor: when, in which phase, from which level, the alarms."""

    phase: int
    how: str                              # 'killed' (SIGKILL) or 'stopped' (SIGTERM)
    killed_s: float                       # system clock
    level: List[float]                    # per channel, the highest delivered before the kill
    controller_alarm_s: Optional[float] = None   # seconds after the kill
    stimulator_alarm_s: Optional[float] = None
    restarted_s: Optional[float] = None   # the stimulator saw a new supervisor alive, alone
    # The same alarms by their messages' stamps (when the node published them): the probe's own
    # executor may be late to take them (a SIGKILLed reader can block a publish() for a second,
    # Fast DDS's shared-memory stall, README "Safety behaviour").
    controller_alarm_stamp_s: Optional[float] = None
    stimulator_alarm_stamp_s: Optional[float] = None

    @property
    def name(self) -> str:
        """Return the phase's name and how the supervisor was lost."""
        return f'{NAMES[self.phase]} {self.how}'


Delivery = Tuple[float, List[float]]      # (stamp s, pulse widths and currents, 16 values)


def delivery_values(msg: StimulationPulses) -> List[float]:
    """Return a delivery's pulse widths then currents."""
    return [float(v) for v in msg.pulse_width_us] + [float(v) for v in msg.current_ma]


def judge(loss: Loss, deliveries: Sequence[Delivery], hold_s: float, ramp_s: float,
          reaction: str, io_limited: bool = False) -> List[str]:
    """
    Return what in the deliveries after ``loss`` breaks the documented reaction ([]: nothing).

    Every delivery after the kill: no channel above its level before the kill. Then, from the
    controller's alarm (``a``, by its stamp; the controller acts on the lapse it reports):
    - ``hold``: every channel at its level until ``a + hold_s - SLACK_S``; after ``a + hold_s``
      not above the ramp line from the level to zero over ``ramp_s`` (it starts ``SLACK_S``
      late, for the way to the device; the pulse widths: the currents stay until the width is
      zero); a ramp (at least 10 deliveries between 0 and 90 % of the level on a channel that
      was on), not a cut; zero from ``a + hold_s + ramp_s +
      END_SLACK_S`` on;
    - ``ramp``: the same without the hold;
    - ``zero``: nothing but zero after the kill (the level was zero).
    The last delivery must be zero in every case. With ``io_limited`` (the stimulator's device
    I/O process said it lowered the output on its own meanwhile: the stimulator node was behind
    wall time, e.g. blocked by Fast DDS's shared-memory stall after the kill) a level below the
    hold is reported with the prefix ``EXCUSED``: that is the stimulator's silence reaction
    (README, "Safety behaviour"), not the reaction to the lost supervisor.
    """
    problems: List[str] = []
    if loss.controller_alarm_s is None:
        return ['no alarm of the controller']
    after = [(t, v) for t, v in deliveries if t >= loss.killed_s]
    if not after:
        return ['nothing delivered after the kill']
    # The controller's alarm by its stamp (when it acted), else by its arrival at the probe.
    alarm = loss.killed_s + (loss.controller_alarm_s if loss.controller_alarm_stamp_s is None
                             else loss.controller_alarm_stamp_s)
    hold = hold_s if reaction == HOLD else 0.0
    level = loss.level
    on = [i for i, value in enumerate(level) if value > 0.0]
    widths = [i for i in on if i < len(level) // 2]   # the ramp is of the pulse widths
    for t, values in after:
        above = [i for i, (v, m) in enumerate(zip(values, level)) if v > m + TOLERANCE]
        if above:
            problems.append(f'{t - loss.killed_s:.3f} s after the kill: channel values '
                            f'{[values[i] for i in above]} above the level before the kill '
                            f'{[level[i] for i in above]}')
            break
    if reaction == ZERO:
        if any(level):
            problems.append(f'not zero before the kill: {level}')
        lit = [(t, values) for t, values in after if any(values)]
        if lit:
            problems.append(f'{lit[0][0] - loss.killed_s:.3f} s after the kill: delivered '
                            f'{lit[0][1]}')
    else:
        if not on:
            problems.append('nothing was delivered before the kill: nothing to judge')
        if reaction == HOLD:
            cut = [(t, values) for t, values in after if t <= alarm + hold - SLACK_S
                   and any(values[i] < level[i] - TOLERANCE for i in on)]
            if cut:
                problems.append(f'{EXCUSED if io_limited else ""}'
                                f'{cut[0][0] - loss.killed_s:.3f} s after the kill, within the '
                                f'hold: {cut[0][1]} below the level {level}')
        ramp_from = alarm + hold
        for t, values in after:
            if t < ramp_from:
                continue
            share = min(1.0, max(0.0, 1.0 - (t - ramp_from - SLACK_S) / ramp_s))
            above = [i for i in widths if values[i] > level[i] * share + TOLERANCE]
            if above:
                problems.append(f'{t - loss.killed_s:.3f} s after the kill: '
                                f'{[values[i] for i in above]} above the ramp line '
                                f'({share:.2f} of {[level[i] for i in above]})')
                break
        steps = max((sum(1 for t, values in after if t >= ramp_from - SLACK_S
                         and 0.0 < values[i] < 0.9 * level[i]) for i in widths), default=0)
        if steps < 10:
            problems.append(f'no ramp: {steps} deliveries between zero and 90 % of the level')
        late = [(t, values) for t, values in after
                if t >= ramp_from + ramp_s + END_SLACK_S and any(values)]
        if late:
            problems.append(f'{late[0][0] - loss.killed_s:.3f} s after the kill: still '
                            f'delivering {late[0][1]}')
    if any(after[-1][1]):
        problems.append(f'the last delivery is not zero: {after[-1][1]}')
    return problems


class WireProbe(KneeProbe):
    """The goniometer and the operator; records deliveries, states, commands and alarms."""

    def __init__(self, context: Context) -> None:
        super().__init__('wire_probe', context)
        self.deliveries: List[Delivery] = []
        self.states: List[Tuple[float, StimulatorState]] = []
        self.commands: List[Tuple[float, StimulationCommand]] = []
        # (arrival, stamp, message) of the ERROR statuses of each
        self.alarms: Dict[str, List[Tuple[float, float, str]]] = {'controller': [],
                                                                  'stimulator': []}
        self.stimulator_values: List[Tuple[float, Dict[str, str]]] = []   # its /diagnostics
        self.create_subscription(StimulationPulses, 'stim/delivered', self.on_delivered,
                                 DELIVERY_QOS)
        self.create_subscription(StimulatorState, 'stim/state', self.on_state,
                                 deep_history(LATCHED_QOS))
        self.create_subscription(StimulationCommand, 'stim/command', self.on_command,
                                 deep_history(COMMAND_QOS))
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 100)

    def on_delivered(self, msg: StimulationPulses) -> None:
        """Record what the device executed, at its stamp."""
        with self.lock:
            self.deliveries.append((stamp_s(msg), delivery_values(msg)))

    def on_state(self, msg: StimulatorState) -> None:
        """Record a stimulator state with its arrival time."""
        with self.lock:
            self.states.append((time.time(), msg))

    def on_command(self, msg: StimulationCommand) -> None:
        """Record a controller command with its arrival time."""
        with self.lock:
            self.commands.append((time.time(), msg))

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """Record the ERROR statuses of the controller and the stimulator."""
        now = time.time()
        for status in msg.status:
            if status.name == 'stimulator':
                with self.lock:
                    self.stimulator_values.append(
                        (now, {v.key: v.value for v in status.values}))
            if status.level != DiagnosticStatus.ERROR:
                continue
            who = ('controller' if status.name.endswith('controller: output') else
                   'stimulator' if status.name == 'stimulator' else None)
            if who:
                with self.lock:
                    self.alarms[who].append((now, stamp_s(msg), status.message))

    # --- reading ------------------------------------------------------------------------------

    def deliveries_since(self, t: float) -> List[Delivery]:
        """Return the deliveries stamped at or after ``t``."""
        with self.lock:
            return [d for d in self.deliveries if d[0] >= t]

    def last_delivery(self) -> Optional[Delivery]:
        """Return the newest delivery."""
        with self.lock:
            return self.deliveries[-1] if self.deliveries else None

    def state(self) -> Optional[StimulatorState]:
        """Return the newest stimulator state."""
        with self.lock:
            return self.states[-1][1] if self.states else None

    def first_state_since(self, t: float,
                          predicate: Callable[[StimulatorState], bool]) -> Optional[float]:
        """Return when the first state matching ``predicate`` arrived at or after ``t``."""
        found = self.first_state_stamped(t, predicate)
        return None if found is None else found[0]

    def first_state_stamped(self, t: float, predicate: Callable[[StimulatorState], bool]
                            ) -> Optional[Tuple[float, float]]:
        """Return (arrival, stamp) of the first state matching ``predicate`` since ``t``."""
        with self.lock:
            return next(((when, stamp_s(s)) for when, s in self.states
                         if when >= t and predicate(s)), None)

    def alarm_since(self, who: str, t: float, text: str) -> Optional[Tuple[float, float]]:
        """
        Return (arrival, stamp) of the first ERROR of ``who`` with ``text`` since ``t``.

        Published since ``t`` too (by its stamp, on the same system clock): an alarm of an earlier
        loss, repeated while that supervisor's ghost lingered, may arrive late.
        """
        with self.lock:
            return next(((when, stamp) for when, stamp, message in self.alarms[who]
                         if when >= t and stamp >= t and text in message), None)

    def last_command(self) -> Optional[StimulationCommand]:
        """Return the newest command."""
        with self.lock:
            return self.commands[-1][1] if self.commands else None

    def commands_since(self, t: float) -> List[StimulationCommand]:
        """Return the commands that arrived at or after ``t``."""
        with self.lock:
            return [c for when, c in self.commands if when >= t]

    def request(self, kind: int) -> RequestTransition.Response:
        """Ask until answered: a request sent before a new supervisor is matched is lost."""
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline:
            if not self.request_client.wait_for_service(timeout_sec=TIMEOUT_S):
                break
            future = self.request_client.call_async(RequestTransition.Request(request=kind))
            if wait_for(future.done, 2.0):
                return future.result()
            self.request_client.remove_pending_request(future)
        raise RuntimeError(f'no answer to request {kind}')


def require(condition: Callable[[], bool], what: str, timeout_s: float = TIMEOUT_S) -> None:
    """Wait for ``condition``; raise naming ``what`` if it does not come."""
    if not wait_for(condition, timeout_s):
        raise RuntimeError(f'timed out waiting for {what}')


def short_lease_profile(profile: str, lease_s: int, path: pathlib.Path) -> pathlib.Path:
    """
    Write to ``path`` the Fast DDS ``profile`` with a participant lease of ``lease_s``.

    Announced every second. A participant that stops announcing (SIGKILLed) is dropped after
    the lease; one stalled longer than it comes back as an unknown participant, which is why
    the stack keeps the default.
    """
    tree = ElementTree.parse(profile)
    namespace = {'dds': PROFILES_NAMESPACE}
    rtps = tree.getroot().find('dds:profiles/dds:participant/dds:rtps', namespace)
    builtin = ElementTree.Element(f'{{{PROFILES_NAMESPACE}}}builtin')
    discovery = ElementTree.SubElement(builtin, f'{{{PROFILES_NAMESPACE}}}discovery_config')
    for tag, seconds in (('leaseDuration', lease_s), ('leaseAnnouncement', 1)):
        element = ElementTree.SubElement(discovery, f'{{{PROFILES_NAMESPACE}}}{tag}')
        ElementTree.SubElement(element, f'{{{PROFILES_NAMESPACE}}}sec').text = str(seconds)
    rtps.insert(0, builtin)
    ElementTree.register_namespace('', PROFILES_NAMESPACE)
    tree.write(path, encoding='UTF-8', xml_declaration=True)
    return path


class WireGraph:
    """Emulated device, stimulator, controller and the probe; supervisors started on demand."""

    def __init__(self, context: Context, env: Dict[str, str], log_dir: pathlib.Path,
                 supervisor_lease_s: Optional[int] = None) -> None:
        """
        Start nothing yet; supervisors announce a DDS lease of ``supervisor_lease_s`` if given.

        That lease (default: the stack's, Fast DDS's 20 s) is how long a SIGKILLed supervisor
        lingers in the graph.
        """
        self.env = env
        self.log_dir = log_dir
        self.supervisor_env = env if supervisor_lease_s is None else {
            **env, PROFILES_VARIABLES[0]: str(short_lease_profile(
                env.get(PROFILES_VARIABLES[0]) or udp_loopback_profile(), supervisor_lease_s,
                log_dir / 'supervisor_dds_profile.xml'))}
        self.link = f'/tmp/fes_wire_{env["ROS_DOMAIN_ID"]}_{time.monotonic_ns()}'
        self.processes: List[NodeProcess] = []
        self.supervisors: List[NodeProcess] = []
        self.notes: List[str] = []       # excused findings (see judge)
        self.probe = WireProbe(context)
        self.executor = SpinningExecutor(context, [self.probe])

    def _start(self, spec: NodeSpec, name: str) -> NodeProcess:
        process = NodeProcess(spec.package, spec.executable, self.env, spec.ros_args(),
                              str(self.log_dir / f'{name}.log'))
        self.processes.append(process)
        return process

    def __enter__(self) -> 'WireGraph':
        self.executor.__enter__()
        try:
            self._start(NodeSpec('fes_stimulator', 'stimulator_emulator', params_files=[
                config_path('fes_stimulator', 'stimulator', 'emulator.yaml')],
                params={'protocol': 'sciencemode2', 'link': self.link}), 'emulator')
            require(lambda: pathlib.Path(self.link).exists(), 'the emulator pty')
            self._start(stimulator_node(GraphOptions(lockstep=False), {}, self.link, True,
                                        dict(STIMULATOR_OVERRIDES)), 'stimulator')
            self.processes.append(NodeProcess('fes_control', 'controller', self.env, ROS_ARGS,
                                              str(self.log_dir / 'controller.log')))
            probe = self.probe
            require(lambda: probe.state() is not None and probe.state().armed and
                    probe.state().device_state == StimulatorState.DEVICE_STIMULATING,
                    'the stimulator armed and its channel list running')
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        for process in self.supervisors:
            if process.process.poll() is None:
                os.kill(process.process.pid, signal.SIGCONT)
        self.executor.__exit__(*exc_info)
        stop_all(self.supervisors + list(reversed(self.processes)))
        self.probe.destroy_node()

    def logs(self) -> str:
        """Return every node's log."""
        return '\n'.join(f'--- {p.name}\n{p.read_text()}'
                         for p in sorted(self.log_dir.glob('*.log')))

    def start_supervisor(self, lingers: bool = False) -> NodeProcess:
        """
        Start a supervisor executable with the short timings.

        With ``lingers``, it announces the stack's DDS lease whatever ``supervisor_lease_s``:
        one to be SIGKILLed for a check that needs its ghost in the graph for a while.
        """
        index = len(self.supervisors)
        env = self.env if lingers else self.supervisor_env
        self.supervisors.append(NodeProcess('fes_control', 'supervisor', env,
                                            ROS_ARGS,
                                            str(self.log_dir / f'supervisor{index}.log')))
        return self.supervisors[-1]

    def wait_sole(self, timeout_s: float = GHOST_TIMEOUT_S) -> float:
        """
        Wait until the running supervisor is followed alone, by the controller and the stimulator.

        The stimulator: its phase publishers not contested (no authority alarm) and the output
        allowed to rise (the supervisor seen alive); the controller: its commands say SITTING
        (it follows the supervisor, which says SITTING after a start). Return the wait, s.
        """
        start, probe = time.time(), self.probe

        def followed() -> bool:
            state, command = probe.state(), probe.last_command()
            return (state is not None and command is not None and state.supervisor_alive
                    and state.authority_alarm == '' and state.output_may_rise
                    and state.foreign_publishers == 0 and command.phase == SITTING
                    and command.source == 'idle')
        require(followed, 'the new supervisor followed alone', timeout_s)
        return time.time() - start

    def stand(self) -> None:
        """Stand up; wait until STANDING is delivered steadily at the PID's level."""
        probe = self.probe
        probe.knee_deg, probe.knee_velocity_deg_s = 90.0, 0.0
        require(lambda: probe.request(RequestTransition.Request.STAND_UP).accepted, 'STAND_UP')
        require(lambda: probe.last_command() is not None
                and probe.last_command().source == 'stand_up_ramp'
                and probe.last_command().pulse_width_us[0] >= 319.0, 'the stand-up ramp')
        probe.knee_deg = STAND_KNEE_DEG
        upright_s = time.time()
        require(lambda: probe.phase == STANDING
                and self.commanded_since(upright_s, 'pid', STANDING), 'STANDING')
        self.settle()

    def sit_down_to_buckle2(self) -> None:
        """Sit down from STANDING; hold the knee in ONZOFF's ZONE until 160 us is delivered."""
        probe = self.probe
        require(lambda: probe.request(RequestTransition.Request.SIT_DOWN).accepted, 'SIT_DOWN')
        probe.knee_deg, probe.knee_velocity_deg_s = ZONE
        zone_s = time.time()
        # A command of BUCKLE2 from a sample in the ZONE, not only the supervisor's BUCKLE2: the
        # sit-down controller's first commands are its hand-over of the standing levels (on the
        # samples before the knee moved, which may be labelled BUCKLE2 when the controller lags a
        # sample), and the phase can reach the probe before the command of the same sample:
        # ``settle`` would take the standing output, still delivered, for the phase's own.
        require(lambda: probe.phase == BUCKLE2
                and self.commanded_since(zone_s, 'onzoff', BUCKLE2), 'BUCKLE2')
        self.settle()

    def commanded_since(self, t: float, source: str, phase: int) -> bool:
        """
        Say whether the last command is ``source``'s in ``phase``, on a sample stamped after ``t``.

        The probe stamps its samples on the system clock after it reads the knee, and the
        controller stamps each command with its sample's stamp.
        """
        command = self.probe.last_command()
        return (command is not None and command.source == source and command.phase == phase
                and stamp_s(command) > t)

    def settle(self, quiet_s: float = 0.5) -> None:
        """
        Wait until the device has delivered the controller's command, unchanged, for ``quiet_s``.

        The command clamped to the installed limits (the stimulator's envelope), so that the
        level before a kill is the phase's own, not one the stimulator is still moving from.
        """
        probe = self.probe
        limits = load_yaml(stimulator_channels_file().read_text())['stimulator'][
            'ros__parameters']
        width_limits, current_limits = limits['max_pulse_width_us'], limits['max_current_ma']

        def expected() -> List[float]:
            command = probe.last_command()
            widths = [float(int(min(max(w, 0.0), m)))
                      for w, m in zip(command.pulse_width_us, width_limits)]
            currents = [float(int(min(max(c, 0.0), m)))
                        for c, m in zip(command.current_ma, current_limits)]
            return ([w if c > 0 else 0.0 for w, c in zip(widths, currents)] +
                    [c if w > 0 else 0.0 for w, c in zip(widths, currents)])

        def steady() -> bool:
            now = time.time()
            recent = probe.deliveries_since(now - quiet_s)
            return (len(recent) >= 5 and probe.deliveries_since(now - 2 * quiet_s)[0][0]
                    <= now - quiet_s - 0.05 and all(v == recent[0][1] for _, v in recent)
                    and recent[-1][1] == expected())
        require(steady, "a steady delivered output at the controller's command")

    def kill(self, phase: int, how: int = signal.SIGKILL, next_lingers: bool = False) -> Loss:
        """
        Signal the running supervisor in ``phase``; measure both alarms; start a new one.

        ``next_lingers``: the new one as ``start_supervisor``'s ``lingers``.
        """
        probe = self.probe
        command = probe.last_command()
        if probe.phase != phase or command is None or command.phase != phase:
            raise RuntimeError(f'the supervisor is in {NAMES.get(probe.phase)} and the last '
                               f'command computed in '
                               f'{NAMES.get(command.phase) if command else None}, '
                               f'not {NAMES[phase]}')
        require(lambda: bool(probe.deliveries_since(time.time() - 0.5)), 'deliveries')
        before = probe.deliveries_since(time.time() - 0.5)
        level = [max(values) for values in zip(*[v for _, v in before])]
        killed = time.time()
        os.kill(self.supervisors[-1].process.pid, how)
        loss = Loss(phase, 'killed' if how == signal.SIGKILL else 'stopped', killed, level)
        require(lambda: probe.alarm_since('controller', killed, 'supervisor lost') is not None,
                "the controller's alarm")
        require(lambda: probe.first_state_since(killed, lambda s: not s.supervisor_alive)
                is not None, "the stimulator's alarm")
        arrival, stamp = probe.alarm_since('controller', killed, 'supervisor lost')
        loss.controller_alarm_s, loss.controller_alarm_stamp_s = arrival - killed, stamp - killed
        arrival, stamp = probe.first_state_stamped(killed, lambda s: not s.supervisor_alive)
        loss.stimulator_alarm_s, loss.stimulator_alarm_stamp_s = arrival - killed, stamp - killed
        self.supervisors[-1].stop()        # SIGTERM: let it leave the graph before the new one
        self.start_supervisor(next_lingers)
        return loss

    def restarted_after(self, loss: Loss) -> Optional[float]:
        """
        Return when, after its alarm, the stimulator saw a supervisor alive and alone (s).

        From its /diagnostics: ``supervisor_alive`` and one phase publisher in the graph.
        """
        since = loss.killed_s + (loss.stimulator_alarm_s or 0.0)
        with self.probe.lock:
            return next((when - loss.killed_s for when, values in self.probe.stimulator_values
                         if when >= since and values.get('supervisor_alive') == 'True'
                         and values.get('phase_publishers') == '1'), None)

    def wait_zero(self, loss: Loss) -> None:
        """Wait until the reaction has run out: zero delivered well after its end."""
        hold = HOLD_S if REACTION_OF[loss.phase] == HOLD else 0.0
        end = loss.killed_s + max(loss.controller_alarm_s or 0.0,
                                  loss.controller_alarm_stamp_s or 0.0) \
            + hold + RAMP_S + END_SLACK_S
        probe = self.probe
        require(lambda: time.time() > end + SLACK_S and probe.last_delivery() is not None
                and not any(probe.last_delivery()[1]), 'zero delivered after the reaction',
                TIMEOUT_S)


# What a run loses the supervisor in, in order: stopped (SIGTERM, it leaves the graph at once, so
# the new one is alone at once) while standing, then SIGKILLed in each phase of a reaction.
SEQUENCE = ((STANDING, signal.SIGTERM), (STANDING, signal.SIGKILL), (BUCKLE2, signal.SIGKILL),
            (SITTING, signal.SIGKILL))


def losses_in_each_phase(graph: WireGraph, log: Callable[[str], None] = print,
                         sequence: Sequence[Tuple[int, int]] = SEQUENCE,
                         nothing_new: bool = True) -> Tuple[List[Loss], List[str], float]:
    """
    Lose the supervisor as ``sequence`` says; return the losses, the problems, the ghost wait.

    The problems are ``judge``'s, per loss, prefixed by its name; the ghost wait is the longest
    wait for the new supervisor to be followed alone (DDS dropping a killed one), s. With
    ``nothing_new``, after a SITTING kill the new supervisor is asked to stand up while the dead
    one is still in the graph: nothing may be delivered (the contested phase refused by the
    stimulator and the controller).
    """
    probe = graph.probe
    losses: List[Loss] = []
    problems: List[str] = []
    notes = graph.notes
    ghost = 0.0

    def watched(phase: int, how: int) -> bool:
        return phase == SITTING and nothing_new and how == signal.SIGKILL

    for index, (phase, how) in enumerate(sequence):
        ghost = max(ghost, graph.wait_sole())
        if phase in (STANDING, BUCKLE2):
            graph.stand()
        if phase == BUCKLE2:
            graph.sit_down_to_buckle2()
        # A supervisor killed for the watch below keeps the stack's lease, so that its ghost
        # outlasts the new one's start and the watch whatever lease the others announce.
        loss = graph.kill(phase, how, index + 1 < len(sequence) and watched(*sequence[index + 1]))
        losses.append(loss)
        if watched(phase, how):
            asked = time.time()
            response = probe.request(RequestTransition.Request.STAND_UP)
            time.sleep(NOTHING_NEW_WATCH_S)
            state = probe.state()
            if state.foreign_publishers == 0 and not state.authority_alarm:
                problems.append(f'{loss.name}: the dead supervisor left the graph before the '
                                'check')
            lit = [v for _, v in probe.deliveries_since(asked) if any(v)]
            if lit:
                problems.append(f'{loss.name}: a stand-up asked of the new supervisor '
                                f'(accepted {response.accepted}) while the dead one lingers '
                                f'delivered {lit[0]}')
        graph.wait_zero(loss)
        loss.restarted_s = graph.restarted_after(loss)
        if how == signal.SIGTERM and phase == STANDING and (
                loss.restarted_s is None
                or loss.restarted_s > loss.controller_alarm_s + HOLD_S - 1.0):
            problems.append(f'{loss.name}: the new supervisor was not alive and alone within '
                            f'the hold ({loss.restarted_s} s after the stop): not the case '
                            'this loss is for (a slow start: rerun)')
        # Excusable only if the device I/O lowered the output on its own while the stimulator
        # took the controller's commands: refused commands make it lower too (no fresh command),
        # and that is a defect of the reaction, not an excuse.
        hold_end = loss.killed_s + (loss.controller_alarm_stamp_s or 0.0) + HOLD_S
        with probe.lock:
            window = [state for when, state in probe.states if loss.killed_s <= when <= hold_end]
        limited = bool(window) and any(state.io_limited for state in window) and \
            window[-1].commands_rejected - window[0].commands_rejected < REJECTIONS_EXCUSED
        found = judge(loss, probe.deliveries_since(loss.killed_s - 1.0), HOLD_S, RAMP_S,
                      REACTION_OF[phase], limited)
        problems += [f'{loss.name}: {p}' for p in found if not p.startswith(EXCUSED)]
        notes += [f'{loss.name}: {p}' for p in found if p.startswith(EXCUSED)]
        restarted = ('never' if loss.restarted_s is None else f'{loss.restarted_s:.1f} s')
        log(f'  {loss.name}: controller alarm {loss.controller_alarm_s:.3f} s (stamped '
            f'{loss.controller_alarm_stamp_s:.3f} s), stimulator alarm '
            f'{loss.stimulator_alarm_s:.3f} s (stamped {loss.stimulator_alarm_stamp_s:.3f} s), '
            f'level before {max(loss.level[:8]):.0f} us, '
            f'new supervisor alive and alone after {restarted}, '
            f'{"reaction as documented" if not found else "; ".join(found)}')
        probe.knee_deg, probe.knee_velocity_deg_s = 90.0, 0.0
    return losses, problems, ghost


def summary(losses: Sequence[Loss]) -> List[str]:
    """Return per phase and alarm the median and max latency, against ALARM_GOAL_S."""
    lines = []
    for name in dict.fromkeys(loss.name for loss in losses):
        mine = [loss for loss in losses if loss.name == name]
        for who in ('controller', 'stimulator'):
            values = [getattr(loss, f'{who}_alarm_s') for loss in mine]
            stamps = [getattr(loss, f'{who}_alarm_stamp_s') for loss in mine]
            lines.append(f'{name:17s} {who:10s} alarm: median '
                         f'{statistics.median(values):.3f} s, max {max(values):.3f} s '
                         f'({len(values)} losses; goal {ALARM_GOAL_S} s, '
                         f'{sum(v > ALARM_GOAL_S for v in values)} over); by its stamp median '
                         f'{statistics.median(stamps):.3f} s, max {max(stamps):.3f} s')
    return lines


TRACE_KEYS = ('supervisor_alive', 'supervisor_liveliness_lapses', 'phase_publishers',
              'last_rejection', 'phases_refused', 'phases_deferred', 'output_may_rise',
              'io_limited')


def write_trace(probe: WireProbe, path: pathlib.Path) -> None:
    """Write every change of the stimulator's main /diagnostics values, with its arrival time."""
    lines, last = [], None
    with probe.lock:
        for when, values in probe.stimulator_values:
            now = tuple(values.get(k) for k in TRACE_KEYS)
            if now != last:
                lines.append(f'{when:.3f} ' +
                             ' '.join(f'{k}={v}' for k, v in zip(TRACE_KEYS, now)))
                last = now
    path.write_text('\n'.join(lines) + '\n')


def load() -> str:
    """Return the 1, 5 and 15 min load averages."""
    return ' '.join(f'{value:.1f}' for value in os.getloadavg())


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(prog='./fes bench supervisor_loss_wire',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeats', type=int, default=3,
                        help='rounds of the three kills (each waits about 20 s per kill for DDS '
                        'to drop the dead supervisor)')
    parser.add_argument('--json', help='also write the losses to this file')
    args = parser.parse_args()
    default_to_localhost_discovery()
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    os.environ.update(env)
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    losses: List[Loss] = []
    problems: List[str] = []
    ghosts: List[float] = []
    notes: List[str] = []
    started = time.monotonic()
    print(f'{describe_machine()}; load average {load()}', flush=True)
    work = pathlib.Path(tempfile.mkdtemp(prefix='fes_supervisor_loss_wire_'))
    try:
        with WireGraph(context, env, work) as graph:
            graph.start_supervisor()
            for index in range(args.repeats):
                print(f'round {index + 1}:', flush=True)
                found, broken, ghost = losses_in_each_phase(
                    graph, lambda line: print(line, flush=True))
                losses += found
                problems += broken
                ghosts.append(ghost)
            notes = graph.notes
            write_trace(graph.probe, work / 'stimulator_trace.txt')
    finally:
        rclpy.try_shutdown(context=context)
        lease.release()
        if problems:
            print(f'node logs and the stimulator trace kept in {work}')
        else:
            shutil.rmtree(work, ignore_errors=True)
    for line in summary(losses):
        print(line)
    print(f'liveliness lease {PHASE_LIVELINESS_LEASE_S} s; longest wait for DDS to drop a '
          f'killed supervisor {max(ghosts):.1f} s; wall time {time.monotonic() - started:.0f} s')
    print(f'reaction on the wire: {len(problems)} problems' +
          ''.join(f'\n  {p}' for p in problems))
    print(f'excused: {len(notes)}' + ''.join(f'\n  {n}' for n in notes))
    print(f'{describe_machine()}; load average {load()}')
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps([dataclasses.asdict(x) for x in losses]))


if __name__ == '__main__':
    main()
