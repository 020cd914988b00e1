"""
``./fes bench plant``: real-time factors of the plant, a batch trial and the node in lockstep.

* bare loop: Pinocchio's ABA and classical RK4 at 10 ms on the same 12-coordinate model with
  no force at all (the floor the plant's cost is measured against);
* plant: ``Plant.advance`` only (P3, standing with the quadriceps on, then sitting down), with
  its integration stages counted, so the cost per stage and its ratio to the bare loop's show;
* batch trial: ``batch.run_trial`` of a sit-down (hold 2 s, open-loop ramp of the quadriceps
  from 320 us to 0 in 2 s, paper 002 strategy 1) with a pass-through envelope, ended 0.5 s
  after seating as ``sit_down_trials`` does, and run for the full 8 s;
* node in lockstep: the real ``plant`` executable with ``mode:=lockstep``, driven by a
  responder in this process that answers each ``/clock`` with ``stim/delivered`` (what the
  emulated stimulator does); simulated seconds per wall second over the run.

Prints the figures and the machine; they are noisy on a shared machine (other work running).
"""

import argparse
import os
import pathlib
import statistics
import threading
import time
from typing import List, Mapping, Tuple

from fes_common.domains import DomainLease
from fes_common.domains import isolated_ros_environment
from fes_common.host import describe_machine
from fes_common.processes import NodeProcess
from fes_common.ros_env import default_to_localhost_discovery
from fes_common.spinning import wait_for
from fes_msgs.msg import StimulationPulses
from fes_plant_sim import batch
from fes_plant_sim.patient import load_named
from fes_plant_sim.plant import Plant
import numpy as np
import pinocchio as pin
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock


class SitDownRamp:
    """Hold 002's standing pattern for ``hold_s``, then ramp it to zero in ``ramp_s``."""

    name = 'open_loop_ramp'

    def __init__(self, hold_s: float = 2.0, ramp_s: float = 2.0) -> None:
        self.hold_s, self.ramp_s = hold_s, ramp_s

    def reset(self) -> None:
        """Nothing to reset."""

    def step(self, t_s: float, angles: Mapping[str, float],
             velocities: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        """Return the ramp's pulse widths and a constant 110 mA."""
        level = min(1.0, max(0.0, 1.0 - (t_s - self.hold_s) / self.ramp_s))
        quadriceps, gluteal = 320.0 * level, 250.0 * level   # paper 002's standing pattern
        return (np.array([quadriceps, 0, gluteal, 0, quadriceps, 0, gluteal, 0], float),
                np.full(8, 110.0))


class PassThrough:
    """An envelope that delivers what it is commanded (to time the envelope calls' path)."""

    def __init__(self) -> None:
        self.last = (np.zeros(8), np.zeros(8))

    def command(self, t_s: float, pw: np.ndarray, cur: np.ndarray) -> None:
        """Store the command."""
        self.last = (pw, cur)

    def output(self, t_s: float) -> Tuple[np.ndarray, np.ndarray]:
        """Return the last command."""
        return self.last


def bench_bare(seconds: float) -> Tuple[float, float]:
    """Return the CPU real-time factor and the CPU time per stage (us) of ABA + RK4 alone."""
    plant = Plant(load_named('p3_paper000'))
    model, data = plant.model, plant.data
    q, v, tau = plant.standing_posture(), np.zeros(plant.nv), np.zeros(plant.nv)
    h = batch.CONTROL_PERIOD_S
    steps = int(seconds / h)
    cpu = time.process_time()
    for _ in range(steps):
        a1 = pin.aba(model, data, q, v, tau).copy()
        v2 = v + 0.5 * h * a1
        a2 = pin.aba(model, data, q + 0.5 * h * v, v2, tau).copy()
        v3 = v + 0.5 * h * a2
        a3 = pin.aba(model, data, q + 0.5 * h * v2, v3, tau).copy()
        v4 = v + h * a3
        a4 = pin.aba(model, data, q + h * v3, v4, tau).copy()
        q = q + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
        v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    spent = time.process_time() - cpu
    return seconds / spent, spent / (4 * steps) * 1e6


def bench_plant(seconds: float) -> Tuple[float, float, float, float]:
    """Return wall and CPU real-time factors, CPU us per stage and stages per period."""
    plant = Plant(load_named('p3_paper000'))
    plant.reset('standing')
    controller = SitDownRamp()
    start, cpu = time.perf_counter(), time.process_time()
    steps = int(seconds / batch.CONTROL_PERIOD_S)
    for k in range(steps):
        pw, cur = controller.step(k * batch.CONTROL_PERIOD_S, {}, {})
        plant.set_stimulation(pw, cur)
        if k == 0:
            plant.muscles.settle()
        plant.advance(batch.CONTROL_PERIOD_S)
    wall, spent = time.perf_counter() - start, time.process_time() - cpu
    return (seconds / wall, seconds / spent, spent / plant.evaluations * 1e6,
            plant.evaluations / steps)


def bench_batch(trials: int, stop_when_seated: bool) -> Tuple[List[float], List[float], float]:
    """Return wall and CPU real-time factors of sit-down trials and their mean length (s)."""
    profile = load_named('p3_paper000')
    wall, cpu, length = [], [], []
    for _ in range(trials):
        trace = batch.run_trial(profile, SitDownRamp(), 8.0, envelope=PassThrough(),
                                stop_when_seated=stop_when_seated)
        wall.append(trace.real_time_factor())
        cpu.append(trace.real_time_factor(cpu=True))
        length.append(float(trace.t[-1]) + batch.CONTROL_PERIOD_S)
    return wall, cpu, statistics.mean(length)


def process_cpu_s(pid: int) -> float:
    """Return the user + system CPU seconds of process ``pid`` (from /proc)."""
    fields = pathlib.Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Responder(Node):
    """Answer each /clock with stim/delivered stamped at that time (the emulator's role)."""

    def __init__(self, context: Context) -> None:
        super().__init__('bench_responder', context=context)
        self.pub = self.create_publisher(StimulationPulses, 'stim/delivered',
                                         QoSProfile(depth=10,
                                                    reliability=ReliabilityPolicy.RELIABLE))
        self.create_subscription(Clock, '/clock', self._on_clock, 10)
        self.latest = -1.0
        self.lock = threading.Lock()

    def _on_clock(self, msg: Clock) -> None:
        pulses = StimulationPulses()
        pulses.header.stamp = msg.clock
        pulses.pulse_width_us = [320.0, 0.0, 0.0, 0.0, 320.0, 0.0, 0.0, 0.0]
        pulses.current_ma = [110.0] * 8
        pulses.pulses_per_period = [1] * 8
        pulses.frequency_hz = [25.0] * 8
        self.pub.publish(pulses)
        with self.lock:
            self.latest = Time.from_msg(msg.clock).nanoseconds * 1e-9


def bench_node(wall_seconds: float) -> Tuple[float, float, float]:
    """Return (wall real-time factor, node-CPU real-time factor, simulated s) in lockstep."""
    lease = DomainLease()
    context = Context()
    try:
        env = isolated_ros_environment(lease.domain_id)
        default_to_localhost_discovery()   # this process too: the same transport as its nodes
        rclpy.init(context=context, domain_id=lease.domain_id)
        responder = Responder(context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(responder)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        params = ['-p', 'mode:=lockstep', '-p', 'initial_posture:=standing',
                  '-p', 'lockstep.wait_timeout_s:=2.0']
        with NodeProcess('fes_plant_sim', 'plant', env, params) as node:
            if not wait_for(lambda: responder.latest > 0.05, 30.0):
                raise RuntimeError('the plant node did not start stepping')
            with responder.lock:
                sim0 = responder.latest
            wall0, cpu0 = time.perf_counter(), process_cpu_s(node.process.pid)
            time.sleep(wall_seconds)
            with responder.lock:
                sim1 = responder.latest
            wall1, cpu1 = time.perf_counter(), process_cpu_s(node.process.pid)
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=5.0)
        responder.destroy_node()
        simulated = sim1 - sim0
        return simulated / (wall1 - wall0), simulated / max(cpu1 - cpu0, 1e-9), simulated
    finally:
        rclpy.try_shutdown(context=context)
        lease.release()


def main() -> None:
    """Print the three real-time factors and the machine."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--trials', type=int, default=5, help='batch trials to time')
    parser.add_argument('--node-seconds', type=float, default=5.0,
                        help='wall seconds to run the node in lockstep')
    args = parser.parse_args()
    print(f'machine: {describe_machine()}')
    load = os.getloadavg()
    print(f'load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} '
          f'(figures drop when other work shares the cores)')
    bare, bare_stage = bench_bare(10.0)
    print(f'bare Pinocchio ABA + RK4 at 10 ms, same model, no forces: {bare:.0f}x real time '
          f'per CPU second, {bare_stage:.1f} us per stage')
    wall, cpu, stage, stages = bench_plant(10.0)
    print(f'plant.advance alone (P3, 10 s simulated: 2 s standing, ramp down, seated): '
          f'real-time factor {wall:.0f}x wall, {cpu:.0f}x per CPU second; {stage:.0f} us per '
          f'stage ({stage / bare_stage:.1f}x the bare stage), {stages:.1f} stages per 10 ms '
          f'period; the bare loop is {bare / cpu:.1f}x faster per CPU second')
    for stop, what in ((True, 'ended 0.5 s after seating, as sit_down_trials runs it'),
                       (False, 'the full 8 s, 4 of them seated')):
        wall_f, cpu_f, length = bench_batch(args.trials, stop)
        print(f'batch sit-down trial (P3, open-loop ramp, envelope; {what}; {length:.1f} s): '
              f'real-time factor median {statistics.median(wall_f):.0f}x wall (min '
              f'{min(wall_f):.0f}x, max {max(wall_f):.0f}x), {statistics.median(cpu_f):.0f}x '
              f'per CPU second, {args.trials} trials')
    factor, per_cpu, simulated = bench_node(args.node_seconds)
    print(f'plant node in lockstep with a responder: real-time factor {factor:.1f}x wall '
          f'({simulated:.2f} s simulated in {args.node_seconds:.1f} s), {per_cpu:.1f}x per '
          f'CPU second of the node')


if __name__ == '__main__':
    main()
