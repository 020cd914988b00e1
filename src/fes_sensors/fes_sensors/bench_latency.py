"""
Benchmark: frame-received to message-published latency of a sensor node at 200 Hz.

Run: ``./fes bench sensors_latency [--board gyro] [--rate-hz 200] [--seconds 10]
[--source serial|sim]``. The real node executable runs as a child process on its own ROS
domain. With ``serial`` (the default) this process writes the board's frames to a
pseudo-terminal the node reads; with ``sim`` it publishes AcquisitionFrames on the plant topic.
The node measures, per frame, the time from the bytes (or message) arriving to the last of its
messages being published, and reports p50, p99 and max of its last 2000 frames on
/diagnostics; this process prints them with the machine, and also the delivery delay of the
messages to a subscriber here (from the node's receive stamp with ``serial``, from the
frame's stamp with ``sim``, DDS included).
"""

import argparse
import shutil
import tempfile
import threading
import time
from typing import Callable, Dict, List

from diagnostic_msgs.msg import DiagnosticArray
from fes_common.domains import DomainLease, isolated_ros_environment
from fes_common.host import describe_machine
from fes_common.processes import NodeProcess
from fes_common.qos import SENSOR_QOS
from fes_common.ros_env import default_to_localhost_discovery
from fes_common.spinning import SpinningExecutor, wait_for
from fes_msgs.msg import AcquisitionFrame
from fes_sensors.boards import board, BOARD_NAMES
from fes_sensors.graph_probes import Collector
from fes_sensors.pty_board import PtyBoard
from geometry_msgs.msg import WrenchStamped
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState

# The first message each node publishes per frame, to time delivery to a subscriber.
PROBE_TOPIC = {'goniometer': (JointState, 'joint_states'), 'gyro': (Imu, 'imu/pelvis'),
               'handle': (WrenchStamped, 'handles/left')}


def paced(rate_hz: float, seconds: float, stop: threading.Event,
          send: Callable[[int], None]) -> int:
    """Call ``send(k)`` at ``rate_hz`` on absolute deadlines for ``seconds``; return calls."""
    period = 1.0 / rate_hz
    start = time.perf_counter()
    k = 0
    while not stop.is_set() and k < int(rate_hz * seconds):
        deadline = start + k * period
        delay = deadline - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        send(k)
        k += 1
    return k


def figures(diagnostics: DiagnosticArray) -> Dict[str, str]:
    """Return the key-values of the first status of a DiagnosticArray."""
    return {kv.key: kv.value for kv in diagnostics.status[0].values}


def run(board_name: str, rate_hz: float, seconds: float, source: str) -> Dict[str, float]:
    """Run one measurement; return the node's latency figures and the delivery delays."""
    spec = board(board_name)
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    context = Context()
    default_to_localhost_discovery()   # this process too: the same transport as its nodes
    rclpy.init(context=context, domain_id=lease.domain_id)
    workdir = tempfile.mkdtemp(prefix='fes_bench_')
    pty_board = PtyBoard(spec, f'{workdir}/board')
    try:
        args = ['-p', f'source:={source}', '-p', 'health.period_s:=0.5',
                '-p', 'health.stale_timeout_s:=1.0']
        if source == 'serial':
            pty_board.plug()
            args += ['-p', f'port:={pty_board.link}']
        probe = Collector('latency_probe', context=context)
        probe.collect(DiagnosticArray, '/diagnostics', 10)
        delays: List[float] = []
        if board_name in PROBE_TOPIC:
            msg_type, topic = PROBE_TOPIC[board_name]

            def on_message(msg: object) -> None:
                now = probe.get_clock().now().nanoseconds
                stamp = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
                delays.append((now - stamp) * 1e-9)
            probe.create_subscription(msg_type, topic, on_message, SENSOR_QOS)
        sender = Node('latency_plant', context=context)
        raw_pub = sender.create_publisher(AcquisitionFrame, f'plant/raw/{spec.name}',
                                          SENSOR_QOS)
        counts = [0] * spec.channels

        def send(k: int) -> None:
            if source == 'serial':
                pty_board.write(pty_board.encode(k, counts))
            else:
                frame = AcquisitionFrame()
                frame.header.stamp = sender.get_clock().now().to_msg()
                frame.board = spec.name
                frame.sequence = k
                frame.counts = counts
                raw_pub.publish(frame)

        with NodeProcess('fes_sensors', spec.name, env, ros_args=args) as node, \
                SpinningExecutor(context, [probe, sender]):
            if not wait_for(lambda: probe.last('/diagnostics') is not None, 30.0):
                raise RuntimeError(f'the {spec.name} node published no diagnostics')
            if source == 'sim':
                wait_for(lambda: sender.count_subscribers(f'plant/raw/{spec.name}') > 0, 10.0)
            stop = threading.Event()
            sent = paced(rate_hz, seconds, stop, send)
            wait_for(lambda: int(figures(probe.last('/diagnostics'))['latency_count'])
                     >= min(sent, 2000) * 0.95
                     and int(figures(probe.last('/diagnostics'))['frames_received'])
                     >= sent * 0.95, 5.0)
            # One more report after the last frame.
            last = probe.last('/diagnostics')
            wait_for(lambda: probe.last('/diagnostics') is not last, 5.0)
            result = figures(probe.last('/diagnostics'))
            node.stop()
        result_f = {key: float(result[key]) for key in (
            'latency_p50_s', 'latency_p99_s', 'latency_max_s', 'latency_count',
            'frames_received', 'frames_corrupted', 'frames_dropped')}
        result_f['sent'] = float(sent)
        if delays:
            steady = np.array(delays[len(delays) // 10:])
            result_f['delivery_p50_s'] = float(np.percentile(steady, 50))
            result_f['delivery_p99_s'] = float(np.percentile(steady, 99))
            result_f['delivery_max_s'] = float(np.max(steady))
        return result_f
    finally:
        pty_board.unplug()
        shutil.rmtree(workdir, ignore_errors=True)
        rclpy.try_shutdown(context=context)
        lease.release()


def main() -> None:
    """Parse the arguments, run, print the figures and the machine."""
    parser = argparse.ArgumentParser(description='sensor node latency at 200 Hz')
    parser.add_argument('--board', choices=BOARD_NAMES, default='gyro')
    parser.add_argument('--rate-hz', type=float, default=200.0)
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--source', choices=('serial', 'sim'), default='serial')
    args = parser.parse_args()
    result = run(args.board, args.rate_hz, args.seconds, args.source)
    ms = 1e3
    print(f'machine: {describe_machine()}')
    print(f'{args.board} node, source {args.source}, {args.rate_hz:.0f} Hz for '
          f'{args.seconds:.0f} s: {result["sent"]:.0f} frames sent, '
          f'{result["frames_received"]:.0f} received, {result["frames_corrupted"]:.0f} '
          f'corrupted, {result["frames_dropped"]:.0f} dropped')
    print(f'frame received -> messages published (node, last {result["latency_count"]:.0f}'
          f' frames up to 2000): p50 {result["latency_p50_s"] * ms:.3f} ms, '
          f'p99 {result["latency_p99_s"] * ms:.3f} ms, max {result["latency_max_s"] * ms:.3f} ms')
    if 'delivery_p50_s' in result:
        origin = ('node receive stamp' if args.source == 'serial'
                  else 'frame stamp at the sender (two DDS hops)')
        print(f'{origin} -> subscriber here: '
              f'p50 {result["delivery_p50_s"] * ms:.3f} ms, '
              f'p99 {result["delivery_p99_s"] * ms:.3f} ms, '
              f'max {result["delivery_max_s"] * ms:.3f} ms')


if __name__ == '__main__':
    main()
