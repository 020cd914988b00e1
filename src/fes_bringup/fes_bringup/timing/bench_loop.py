"""
Benchmark: closed-loop latency of the real-time graph, sensor bytes in to stimulation bytes out.

Run: ``./fes bench loop-latency [--seconds 20] [--rates 100 200]`` (or ``python -m
fes_bringup.timing.bench_loop``). Black box, no hooks in the nodes: this process plays the
goniometer board (frames written to a pty that the real ``goniometer`` node reads with
``source: serial``) and the stimulator device (fes_stimulator's emulated RehaStim 2 on the pty the
real ``stimulator`` node writes to), and publishes a fixed phase (STANDING) for the real
``controller`` node. The knee angle follows a sawtooth so that each sample's command is told
apart (``timing.pattern``). Latency = time the device read the packet carrying sample k's pulse
width - time frame k was written; a deadline miss = that packet read after frame k + 1 was
written. In the same run, three bare rclpy relays over the same hops (pty, JointState,
StimulationCommand, pty) give the baseline. CPU share per node from /proc/<pid>/stat over the
measured window. Figures are printed with the machine; nothing is asserted.
"""

import argparse
import dataclasses
import math
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from fes_bringup.graph import NodeSpec, stimulator_channels_file
from fes_bringup.timing import baseline_nodes, pattern
from fes_bringup.timing.proc_stats import cpu_seconds
from fes_bringup.timing.pty_device import TimedDevice, TimedReader
from fes_bringup.timing.sample_matching import LatencyFigures, SampleMatcher
from fes_common.config import config_path
from fes_common.contract import PHASE_LIVELINESS_ASSERT_S
from fes_common.domains import DomainLease, isolated_ros_environment
from fes_common.host import describe_machine
from fes_common.processes import NodeProcess, stop_all
from fes_common.pty_link import PtyLink
from fes_common.qos import LATCHED_QOS, PHASE_QOS
from fes_common.ros_env import default_to_localhost_discovery
from fes_control.controllers.factory import default_parameter_file
from fes_msgs.msg import Phase, StimulatorState
from fes_sensors.boards import board
from fes_sensors.pty_board import PtyBoard
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

READY_TIMEOUT_S = 60.0    # graph start on a loaded 2-core machine
REARM_RETRY_S = 2.0       # between re-arms of a stimulator that latched a fault at start-up
WARMUP_S = 1.0            # discarded: current ramp-up, first discovery, caches


@dataclasses.dataclass
class ChainResult:
    """The figures of one chain at one rate."""

    chain: str
    rate_hz: float
    latency: LatencyFigures
    cpu_percent: Dict[str, float]
    unmatched_packets: int
    load_average: float = 0.0    # 1-minute load average of the machine at the end


def project_nodes(gonio_link: str, stim_link: str) -> List[NodeSpec]:
    """Return the three real-time nodes of the measured loop."""
    controller_params = dict(pattern.CONTROLLER_OVERRIDES)
    return [
        NodeSpec('fes_sensors', 'goniometer',
                 params_files=[config_path('fes_sensors', 'sensors', 'goniometer.yaml')],
                 params={'source': 'serial', 'port': gonio_link}),
        NodeSpec('fes_control', 'controller',
                 params_files=[default_parameter_file()],
                 params=controller_params),
        # The rate bounds at their maxima (the device's maximum in 0.1 s), far above the
        # sawtooth's 4 us per sample, so the envelope passes each distinct command as it is;
        # the limits still apply. The benchmark's own node sends the phase.
        NodeSpec('fes_stimulator', 'stimulator',
                 params_files=[stimulator_channels_file()],
                 params={'port': stim_link, 'autostart': True,
                         'envelope.max_rise_pulse_width_us_s': 5000.0,
                         'envelope.max_rise_current_ma_s': 1260.0,
                         'envelope.max_rise_charge_nc_s': 630000.0,
                         'authority.supervisor_node': '/loop_bench_phase'}),
    ]


class ChildProcess:
    """``python -m MODULE ARGS`` as a child process; SIGINT, then SIGKILL, on stop."""

    def __init__(self, args: List[str], env: Dict[str, str], log: pathlib.Path) -> None:
        self._log = open(log, 'w')
        self.process = subprocess.Popen([sys.executable, '-m'] + args, env=env,
                                        stdout=self._log, stderr=subprocess.STDOUT)

    def stop(self) -> None:
        """Stop the process."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._log.close()


def drive(rate_hz: float, seconds: float, matcher: SampleMatcher, lock: threading.Lock,
          send: Callable[[int], None], expected: Callable[[int], Sequence[float]],
          check: Callable[[], None]) -> Tuple[int, int]:
    """
    Write frames on absolute deadlines until the loop answers, then warm up, then measure.

    Return the first and the end sample index of the measured window.
    """
    period = 1.0 / rate_hz
    start = time.perf_counter()
    k = 0
    first: Optional[int] = None
    end: Optional[int] = None
    give_up = start + READY_TIMEOUT_S
    while end is None or k <= end:   # frame `end` closes the last deadline
        deadline = start + k * period
        delay = deadline - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        with lock:
            matcher.add_sample(time.perf_counter(), expected(k))
        send(k)
        k += 1
        if first is None:
            if matcher.answers:
                first = k + int(WARMUP_S * rate_hz)
                end = first + int(seconds * rate_hz)
            elif time.perf_counter() > give_up:
                raise RuntimeError(f'no answer from the loop within {READY_TIMEOUT_S:.0f} s')
            if k % int(rate_hz) == 0:
                check()
    return first, end


def cpu_shares(pids: Dict[str, int], window: Callable[[], None]) -> Dict[str, float]:
    """Run ``window()`` and return each process's CPU share over it, % of one core."""
    before = {name: cpu_seconds(pid) for name, pid in pids.items()}
    t0 = time.perf_counter()
    window()
    wall = time.perf_counter() - t0
    shares = {}
    for name, pid in pids.items():
        after = cpu_seconds(pid)
        if after is not None and before[name] is not None:
            shares[name] = 100.0 * (after - before[name]) / wall
    return shares


def measure(chain: str, rate_hz: float, seconds: float, matcher: SampleMatcher,
            lock: threading.Lock, send: Callable[[int], None],
            expected: Callable[[int], Sequence[float]], pids: Dict[str, int],
            check: Callable[[], None]) -> ChainResult:
    """Drive one chain, measuring CPU over the whole run after the loop first answered."""
    window: Dict[str, Tuple[int, int]] = {}

    def run() -> None:
        window['k'] = drive(rate_hz, seconds, matcher, lock, send, expected, check)
        time.sleep(0.2)   # the last answers

    shares = cpu_shares(pids, run)
    first, end = window['k']
    with lock:
        figures = matcher.figures(first, end)
    return ChainResult(chain, rate_hz, figures, shares, matcher.unmatched_packets,
                       os.getloadavg()[0])


def run_project(rate_hz: float, seconds: float, env: Dict[str, str], context: Context,
                work: pathlib.Path) -> ChainResult:
    """Measure the project's loop at one rate."""
    gonio = PtyBoard(board('goniometer'), str(work / f'gonio_{rate_hz:.0f}'))
    gonio.plug()
    device = TimedDevice(str(work / f'stim_{rate_hz:.0f}'))
    matcher = SampleMatcher(tolerance=pattern.MATCH_TOLERANCE_US)
    lock = threading.Lock()
    params = pattern.controller_parameters()
    cycle = pattern.TEETH ** 2
    widths = pattern.expected_pulse_widths(cycle, params)

    last_packet: List[List[float]] = []

    def on_delivery(t_s: float, pulse_widths: List[float]) -> None:
        with lock:
            matcher.add_packet(t_s, [pulse_widths[c] for c in pattern.QUADRICEPS])
            last_packet[:] = [pulse_widths]

    device.on_delivery = on_delivery
    device.start()
    node = Node('loop_bench_phase', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    states: List[StimulatorState] = []
    node.create_subscription(StimulatorState, 'stim/state', states.append, LATCHED_QOS)
    # The controller follows only a phase publisher that asserts its liveliness (PHASE_QOS).
    publisher = node.create_publisher(Phase, 'phase', PHASE_QOS)
    node.create_timer(PHASE_LIVELINESS_ASSERT_S, publisher.assert_liveliness,
                      clock=Clock(clock_type=ClockType.STEADY_TIME))
    phase = Phase(phase=Phase.STANDING, previous_phase=Phase.STANDING_UP, reason='benchmark')
    phase.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(phase)
    processes = []
    try:
        for spec in project_nodes(gonio.link, device.reader.endpoint.link):
            processes.append((spec.executable, NodeProcess(
                spec.package, spec.executable, env, ros_args=spec.ros_args(),
                log_path=str(work / f'{spec.executable}_{rate_hz:.0f}.log'))))

        def check() -> None:
            for name, process in processes:
                if process.process.poll() is not None:
                    raise RuntimeError(f'{name} exited; see {work}/{name}_{rate_hz:.0f}.log')

        # A link fault at start-up (this process's emulated device answering late on a loaded
        # machine) is latched by the stimulator, as it must be: re-armed, as an operator would.
        rearm = node.create_client(Trigger, 'stimulator/rearm')
        rearmed_at = -math.inf
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not (states and states[-1].device_state == StimulatorState.DEVICE_STIMULATING):
            if time.monotonic() > deadline:
                raise RuntimeError('the stimulator never reached STIMULATING')
            faulted = states and (states[-1].device_state == StimulatorState.DEVICE_FAULT or
                                  states[-1].envelope_state == StimulatorState.ENVELOPE_FAULT)
            if faulted and time.monotonic() - rearmed_at > REARM_RETRY_S:
                rearmed_at = time.monotonic()
                print(f'start-up: the stimulator latched "{states[-1].fault}"; re-armed',
                      flush=True)
                rearm.call_async(Trigger.Request())
            check()
            executor.spin_once(timeout_sec=0.05)
        spinner = threading.Thread(target=lambda: _spin_until(executor, processes), daemon=True)
        spinner.start()
        pids = {name: process.process.pid for name, process in processes}
        try:
            return measure('project', rate_hz, seconds, matcher, lock,
                           lambda k: gonio.write(gonio.encode(k, pattern.sample_counts(k))),
                           lambda k: widths[k % cycle], pids, check)
        except RuntimeError as error:
            with lock:
                packet = last_packet[0] if last_packet else None
            raise RuntimeError(f'{error}; last packet the device read: {packet}; last stim/state: '
                               f'{describe_state(states[-1]) if states else None}') from error
    finally:
        stop_all(process for _, process in processes)
        executor.shutdown()
        node.destroy_node()
        device.stop()
        gonio.unplug()


def describe_state(state: StimulatorState) -> str:
    """Return the fields of a stim/state that say why the output is what it is."""
    return (f'device {state.device_state}, envelope {state.envelope_state}, armed {state.armed}, '
            f'pulse widths {list(state.pulse_width_us)}, source "{state.last_command_source}", '
            f'command age {state.command_age_s:.3f} s, received {state.commands_received}, '
            f'rejected {state.commands_rejected}, fault "{state.fault}", authority alarm '
            f'"{state.authority_alarm}", supervisor alive {state.supervisor_alive}, may rise '
            f'{state.output_may_rise}, foreign publishers {state.foreign_publishers}')


def _spin_until(executor: SingleThreadedExecutor, processes: list) -> None:
    try:
        while all(p.process.poll() is None for _, p in processes):
            executor.spin_once(timeout_sec=0.1)
    except Exception:  # noqa: B902 - the executor was shut down: the run is over
        pass


def run_baseline(rate_hz: float, seconds: float, env: Dict[str, str],
                 work: pathlib.Path) -> ChainResult:
    """Measure the bare rclpy relays at one rate."""
    gonio = PtyBoard(board('goniometer'), str(work / f'base_in_{rate_hz:.0f}'))
    gonio.plug()
    matcher = SampleMatcher()
    lock = threading.Lock()
    pending = bytearray()

    def on_bytes(data: bytes, now: float) -> bytes:
        pending.extend(data)
        while len(pending) >= baseline_nodes.PACKET_BYTES:
            sequence = baseline_nodes.decode_packet(bytes(pending[:baseline_nodes.PACKET_BYTES]))
            del pending[:baseline_nodes.PACKET_BYTES]
            with lock:
                matcher.add_packet(now, (float(sequence),))
        return b''

    reader = TimedReader(PtyLink(str(work / f'base_out_{rate_hz:.0f}')), on_bytes)
    reader.start()
    module = 'fes_bringup.timing.baseline_nodes'
    relays = {}
    try:
        for role, args in (('out', [reader.endpoint.link]), ('mid', []), ('in', [gonio.link])):
            relays[role] = ChildProcess([module, role] + args, env,
                                        work / f'baseline_{role}_{rate_hz:.0f}.log')

        def check() -> None:
            for role, relay in relays.items():
                if relay.process.poll() is not None:
                    raise RuntimeError(f'baseline relay {role} exited; see {work}')

        pids = {f'baseline_{role}': relay.process.pid for role, relay in relays.items()}
        return measure('baseline', rate_hz, seconds, matcher, lock,
                       lambda k: gonio.write(gonio.encode(k, pattern.sample_counts(k))),
                       lambda k: (float(k),), pids, check)
    finally:
        for relay in relays.values():
            relay.stop()
        reader.stop()
        gonio.unplug()


def run(rates: List[float], seconds: float) -> List[ChainResult]:
    """Measure the project loop and the baseline, side by side, at each rate."""
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    work = pathlib.Path(tempfile.mkdtemp(prefix='fes_loop_bench_'))
    context = Context()
    default_to_localhost_discovery()   # this process too: the same transport as its nodes
    rclpy.init(context=context, domain_id=lease.domain_id)
    results = []
    try:
        for rate in rates:
            results.append(run_project(rate, seconds, env, context, work))
            results.append(run_baseline(rate, seconds, env, work))
    finally:
        rclpy.try_shutdown(context=context)
        lease.release()
    return results


def report(results: List[ChainResult], seconds: float) -> str:
    """Return the latency table, the ratios and the CPU shares."""
    lines = [f'machine: {describe_machine()}',
             f'closed loop, sensor frame written -> stimulation packet read, {seconds:.0f} s '
             f'per chain and rate (after {WARMUP_S:.0f} s warm-up)',
             f'{"rate":>6} {"chain":9} {"p50 ms":>8} {"p99 ms":>8} {"max ms":>8} {"misses":>6} '
             f'{"answered/samples":>13} load']
    for result in results:
        lines.append(f'{result.rate_hz:4.0f}Hz {result.chain:9} {result.latency.row()} '
                     f'{result.load_average:4.1f}')
    by_key = {(r.chain, r.rate_hz): r for r in results}
    for rate in sorted({r.rate_hz for r in results}):
        project, base = by_key.get(('project', rate)), by_key.get(('baseline', rate))
        if project and base and base.latency.p50_s > 0:
            lines.append(f'{rate:4.0f}Hz project / baseline: p50 x'
                         f'{project.latency.p50_s / base.latency.p50_s:.2f}, p99 x'
                         f'{project.latency.p99_s / base.latency.p99_s:.2f}')
    lines.append('CPU share over the run, % of one core:')
    for result in results:
        shares = ', '.join(f'{name} {share:.1f}' for name, share in result.cpu_percent.items())
        lines.append(f'{result.rate_hz:4.0f}Hz {result.chain:9} {shares}')
    return '\n'.join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    """Parse the arguments, run, print the figures with the machine."""
    parser = argparse.ArgumentParser(prog='./fes bench loop-latency',
                                     description=__doc__.split('\n\n')[1])
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='measured seconds per chain and rate (default: %(default)s)')
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 200.0])
    args = parser.parse_args(argv)
    results = run(args.rates, args.seconds)
    print(report(results, args.seconds))
    return 0


if __name__ == '__main__':
    sys.exit(main())
