"""
Benchmark: command-received to bytes-written latency of the stimulator node, at 100 Hz.

``./fes bench stim_latency [--duration 60] [--protocol sciencemode2]`` starts the emulator as a
process (on a pty), runs the real StimulatorNode in this process, and a publisher process that
sends a StimulationCommand every 10 ms. For each command it measures, inside the node, the time
from the subscription callback's entry to the return of the serial write (p50, p99, max), and
the publish-to-written time from the command's stamp. Prints the machine. Figures from a shared
machine are noisy: run it on an idle one for numbers to quote.
"""

import argparse
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import time
from typing import List

from fes_common.host import describe_machine
from fes_common.ros_env import default_to_localhost_discovery

PERIOD_S = 0.01   # 100 Hz, the controllers' rate (paper 002: sampled at 100 Hz)


def percentile(values: List[float], fraction: float) -> float:
    """Return the nearest-rank percentile of the values."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(fraction * len(ordered)) - 1))]


def run_publisher(duration_s: float) -> None:
    """Publish phase STANDING and a command every 10 ms for ``duration_s`` (child process)."""
    import rclpy
    from fes_common.qos import COMMAND_QOS, LATCHED_QOS
    from fes_msgs.msg import Phase, StimulationCommand
    rclpy.init()
    node = rclpy.create_node('stim_latency_publisher')
    commands = node.create_publisher(StimulationCommand, 'stim/command', COMMAND_QOS)
    phase = node.create_publisher(Phase, 'phase', LATCHED_QOS)
    phase.publish(Phase(phase=Phase.STANDING, previous_phase=Phase.STANDING, reason='bench'))
    sequence = [0]

    def publish() -> None:
        sequence[0] += 1
        msg = StimulationCommand(source='bench', phase=Phase.STANDING, sequence=sequence[0])
        msg.header.stamp = node.get_clock().now().to_msg()
        width = 150.0 + 100.0 * math.sin(sequence[0] * 2 * math.pi / 100)
        msg.pulse_width_us = [width] * 8
        msg.current_ma = [60.0] * 8
        commands.publish(msg)

    node.create_timer(PERIOD_S, publish)
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.try_shutdown()


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='seconds of commands')
    parser.add_argument('--protocol', default='sciencemode2',
                        choices=['sciencemode1', 'sciencemode2'])
    parser.add_argument('--ack-timeout', type=float, default=0.2,
                        help='link.ack_timeout_s (raise it on a loaded machine, where the '
                        "emulator's acks come late and the link rightly faults)")
    parser.add_argument('--emulator-log', default=None, help='file for the emulator output')
    parser.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    default_to_localhost_discovery()
    if args.publisher:
        run_publisher(args.duration)
        return

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from fes_common.domains import DomainLease, isolated_ros_environment
    from fes_common.processes import NodeProcess
    from fes_stimulator import driver
    from fes_stimulator.stimulator_node import StimulatorNode

    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    link = str(pathlib.Path(tempfile.gettempdir()) / f'fes_stim_bench_{os.getpid()}')
    written = [0.0]
    original_write = driver.SerialTransport.write

    def timed_write(self: driver.SerialTransport, data: bytes) -> None:
        original_write(self, data)
        written[0] = time.perf_counter()

    driver.SerialTransport.write = timed_write  # instrument the port, nothing else changes
    received_to_written: List[float] = []
    published_to_written: List[float] = []

    class TimedStimulatorNode(StimulatorNode):
        """The real node, timing each command from callback entry to the write's return."""

        def _on_command(self, msg: object) -> None:
            start = time.perf_counter()
            super()._on_command(msg)
            if written[0] >= start:
                received_to_written.append(written[0] - start)
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                published_to_written.append(time.time() - (time.perf_counter() - written[0])
                                            - stamp)

    emulator = NodeProcess('fes_stimulator', 'stimulator_emulator', env,
                           ['-p', f'protocol:={args.protocol}', '-p', f'link:={link}'],
                           args.emulator_log)
    publisher = None
    rclpy.init()
    try:
        deadline = time.monotonic() + 20.0
        while not os.path.exists(link) and time.monotonic() < deadline:
            time.sleep(0.05)
        node = TimedStimulatorNode(parameter_overrides=[
            Parameter('protocol', value=args.protocol), Parameter('port', value=link),
            Parameter('autostart', value=True), Parameter('link.ack_timeout_s',
                                                          value=args.ack_timeout),
            Parameter('max_pulse_width_us', value=[300.0] * 8),
            Parameter('max_current_ma', value=[100.0] * 8)])
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not (node.core is not None and node.core.active) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        publisher = subprocess.Popen([sys.executable, '-m', 'fes_stimulator.bench_latency',
                                      '--publisher', '--duration', str(args.duration)], env=env)
        end = time.monotonic() + args.duration + 5.0
        while publisher.poll() is None and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        state = node.core.envelope.state.name if node.core else 'unconfigured'
        if node.core is not None and node.core.envelope.state.name == 'FAULT':
            state += f': {node.core.envelope.reason}'
        node.destroy_node()
    finally:
        if publisher is not None and publisher.poll() is None:
            publisher.kill()
        emulator.stop()
        rclpy.try_shutdown()
        lease.release()
    print(f'machine: {describe_machine()}')
    print(f'stimulator {args.protocol}, commands at 100 Hz for {args.duration:.0f} s, '
          f'ack timeout {args.ack_timeout} s, {len(received_to_written)} commands written '
          f'(envelope {state})')
    if not received_to_written:
        print('no command was written: is the graph up?')
        sys.exit(1)
    for name, values in (('command received -> bytes written', received_to_written),
                         ('command published -> bytes written', published_to_written)):
        ms = [v * 1e3 for v in values]
        print(f'{name}: p50 {percentile(ms, 0.5):.3f} ms, p99 {percentile(ms, 0.99):.3f} ms, '
              f'max {max(ms):.3f} ms')


if __name__ == '__main__':
    main()
