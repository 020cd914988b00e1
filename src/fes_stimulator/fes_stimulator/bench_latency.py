"""
Benchmark: command-received to packet-at-the-device latency of the stimulator, at 100 Hz.

``./fes bench stim_latency [--duration 60] [--protocol sciencemode2]`` serves an emulated device
on a pty in this process (no ROS: it records when each packet reaches it), runs the real
StimulatorNode in this process (with its guardian process, which writes the port), and a
publisher process that sends a StimulationCommand every 10 ms, each with a pulse width of its
own. For each command it measures the time from the node's subscription callback's entry to the
device reading the packet (p50, p99, max), and from the command's stamp (published) to the
device. Prints the machine. Figures from a shared machine are noisy: run it on an idle one for
numbers to quote.
"""

import argparse
import math
import os
import pathlib
import subprocess
import sys
import tempfile
import time
from typing import Dict, List

from fes_common.contract import PROTOCOLS
from fes_common.host import describe_machine
from fes_common.ros_env import default_to_localhost_discovery

PERIOD_S = 0.01   # 100 Hz, the controllers' rate (paper 002: sampled at 100 Hz)


def percentile(values: List[float], fraction: float) -> float:
    """Return the nearest-rank percentile of the values."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(fraction * len(ordered)) - 1))]


def command_width(sequence: int) -> float:
    """Return the pulse width of command ``sequence``: 100..299 us and back, 1 us a step."""
    step = sequence % 400
    return 100.0 + (step if step < 200 else 399 - step)


def run_publisher(duration_s: float) -> None:
    """Publish phase STANDING and a command every 10 ms for ``duration_s`` (child process)."""
    import rclpy
    from fes_common.qos import COMMAND_QOS
    from fes_msgs.msg import Phase, StimulationCommand
    from fes_stimulator.phase_publisher import create_phase_publisher
    rclpy.init()
    node = rclpy.create_node('stim_latency_publisher')
    commands = node.create_publisher(StimulationCommand, 'stim/command', COMMAND_QOS)
    phase, _ = create_phase_publisher(node)
    phase.publish(Phase(phase=Phase.STANDING, previous_phase=Phase.STANDING, reason='bench'))
    sequence = [0]

    def publish() -> None:
        sequence[0] += 1
        msg = StimulationCommand(source='bench', phase=Phase.STANDING, sequence=sequence[0])
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pulse_width_us = [command_width(sequence[0])] * 8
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
                        choices=PROTOCOLS)
    parser.add_argument('--ack-timeout', type=float, default=0.2,
                        help='link.ack_timeout_s (raise it on a loaded machine, where the '
                        "emulator's acks come late and the link rightly faults)")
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
    from fes_stimulator.pty_device import PtyDevice
    from fes_stimulator.stimulator_node import StimulatorNode

    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    link = str(pathlib.Path(tempfile.gettempdir()) / f'fes_stim_bench_{os.getpid()}')
    received: Dict[float, float] = {}     # pulse width -> callback entry (monotonic s)
    stamps: Dict[float, float] = {}       # pulse width -> command stamp (wall s)

    class TimedStimulatorNode(StimulatorNode):
        """The real node, noting when each command's callback starts."""

        def _on_command(self, msg: object) -> None:
            received[msg.pulse_width_us[0]] = time.monotonic()
            stamps[msg.pulse_width_us[0]] = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            super()._on_command(msg)

    device = PtyDevice(args.protocol, link)
    publisher = None
    received_to_device: List[float] = []
    published_to_device: List[float] = []
    rclpy.init()
    try:
        deadline = time.monotonic() + 20.0
        node = TimedStimulatorNode(parameter_overrides=[
            Parameter('protocol', value=args.protocol), Parameter('port', value=link),
            Parameter('autostart', value=True), Parameter('link.ack_timeout_s',
                                                          value=args.ack_timeout),
            Parameter('envelope.max_rise_pulse_width_us_s', value=5000.0),
            Parameter('authority.controller_node', value='/stim_latency_publisher'),
            Parameter('authority.supervisor_node', value='/stim_latency_publisher'),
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
            # Match each packet to its command by its pulse width (unique within 4 s).
            with device.lock:
                deliveries, device.deliveries = device.deliveries, []
            for now, wall, delivery in deliveries:
                width = delivery.pulse_width_us[0]
                entry = received.pop(width, None)
                if entry is not None and 0.0 <= now - entry < 2.0:
                    received_to_device.append(now - entry)
                    published_to_device.append(wall - stamps[width])
        state = node.core.envelope.state.name if node.core else 'unconfigured'
        if node.core is not None and node.core.envelope.state.name == 'FAULT':
            state += f': {node.core.envelope.reason}'
        node.destroy_node()
    finally:
        if publisher is not None and publisher.poll() is None:
            publisher.kill()
        device.close()
        rclpy.try_shutdown()
        lease.release()
    print(f'machine: {describe_machine()}')
    print(f'stimulator {args.protocol}, commands at 100 Hz for {args.duration:.0f} s, '
          f'ack timeout {args.ack_timeout} s, {len(received_to_device)} commands reached the '
          f'device (envelope {state})')
    if not received_to_device:
        print('no command reached the device: is the graph up?')
        sys.exit(1)
    for name, values in (('command received -> packet at the device', received_to_device),
                         ('command published -> packet at the device', published_to_device)):
        ms = [v * 1e3 for v in values]
        print(f'{name}: p50 {percentile(ms, 0.5):.3f} ms, p99 {percentile(ms, 0.99):.3f} ms, '
              f'max {max(ms):.3f} ms')


if __name__ == '__main__':
    main()
