"""
``./fes bench recorder``: the highest message rate the recorder records with no drop.

Publishers: ``--publishers`` processes, each publishing its share of the level's rate of
sensor_msgs/JointState (six joints, about 230 bytes of CDR, serialized once and sent as bytes so
that a publisher costs little), reliable, each on a topic of its own. For every level, first
the baseline takes the stream, then the recorder:

- baseline: a bare rclpy node that subscribes raw to the same topics with the recorder's own
  callback (which also takes what else is queued) and only counts: what rclpy's executor and
  take sustain in Python on this machine, without writing anything;
- recorder: the real ``recorder`` executable (its default queue depth and chunking); its file
  is counted after it has finished.

Printed per level and per receiver: the achieved publishing rate, published, received,
dropped, the receiver's CPU time per message received (from /proc: the figure the machine's
load does not inflate much), and the highest achieved rate each received with zero drops;
also BagWriter's own writing rate (no DDS) and the machine with its load.
"""

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional, Tuple

from fes_common.contract import JOINT_NAMES

JOINTS = list(JOINT_NAMES)
RECEIVERS = ('baseline', 'recorder')
DEPTH = 1000            # publisher and subscriber history (keep last): the recorder's default
SETTLE_S = 1.0          # after every publisher matched a subscriber, before a burst


def topic(receiver: str, level: int, worker: int) -> str:
    return f'/bench/{receiver}/level_{level}/w{worker}'


def qos() -> object:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def serialized_samples(count: int) -> List[bytes]:
    """Return ``count`` JointState CDR messages whose stamps carry their number 1..count."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    template = JointState()
    template.header.frame_id = 'bench'
    template.name = JOINTS
    template.position = [0.1 * j for j in range(6)]
    template.velocity = [0.01 * j for j in range(6)]
    head = serialize_message(template)
    # Header stamp: int32 sec, uint32 nanosec right after the 4-byte encapsulation.
    return [head[:4] + (n // 1000).to_bytes(4, 'little') + ((n % 1000) * 1_000_000).to_bytes(
        4, 'little') + head[12:] for n in range(1, count + 1)]


def publisher_worker(worker: int, levels: int, max_messages: int) -> None:
    """Run a publishing process: publish the bursts the driver asks for on stdin."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = Node(f'bench_publisher_{worker}')
    publishers = {(r, k): node.create_publisher(JointState, topic(r, k, worker), qos())
                  for r in RECEIVERS for k in range(levels)}
    messages = serialized_samples(max_messages)
    print('ready', flush=True)
    for line in sys.stdin:
        receiver, level, rate, seconds = line.split()
        publisher = publishers[(receiver, int(level))]
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(SETTLE_S)
        total = min(int(float(rate) * float(seconds)), max_messages)
        start = time.perf_counter()
        sent = 0
        while sent < total:
            due = min(total, int((time.perf_counter() - start) * float(rate)) + 1)
            while sent < due:
                publisher.publish(messages[sent])
                sent += 1
            time.sleep(0.0002)
        print(json.dumps({'sent': sent, 'seconds': time.perf_counter() - start}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def counting_subscriber(prefix: str) -> None:
    """Run the baseline: subscribe raw to topics under ``prefix``, count, print at SIGINT."""
    import rclpy
    from fes_recording.recorder_node import ChannelCallback
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = Node('bench_baseline')
    counts: Dict[str, int] = {}

    def subscribe_new() -> None:
        for name, _ in node.get_topic_names_and_types():
            if name.startswith(prefix) and name not in counts and \
                    node.get_publishers_info_by_topic(name):
                counts[name] = 0

                def count(data: bytes, info: dict, name: str = name) -> None:
                    counts[name] += 1
                callback = ChannelCallback(count)
                callback.subscription = node.create_subscription(
                    JointState, name, callback, qos(), raw=True)
    node.create_timer(0.05, subscribe_new)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    print(json.dumps(counts), flush=True)


def writer_rate(directory: pathlib.Path, count: int = 50_000) -> float:
    """Return messages per second that BagWriter alone writes (JointState-sized messages)."""
    from fes_recording.bag_writer import BagWriter
    data = serialized_samples(1)[0]
    writer = BagWriter(str(directory / 'writer.mcap'))
    channel = writer.add_channel('/bench', 'sensor_msgs/msg/JointState', None, [])
    start = time.perf_counter()
    for i in range(count):
        writer.write(channel, i, data)
    writer.close()
    return count / (time.perf_counter() - start)


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU time of a process so far, from /proc."""
    with open(f'/proc/{pid}/stat') as stat:
        fields = stat.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def recorded_counts(path: pathlib.Path) -> Dict[str, int]:
    from fes_recording import bag_reader
    counts: Dict[str, int] = {}
    for message in bag_reader.iter_raw(str(path)):
        counts[message.topic] = counts.get(message.topic, 0) + 1
    return counts


class Workers:
    """The publishing processes, driven burst by burst."""

    def __init__(self, count: int, levels: int, max_messages: int, env: Dict[str, str]):
        self.processes = [subprocess.Popen(
            [sys.executable, '-m', 'fes_recording.bench_recorder', '--worker', str(w),
             '--levels', str(levels), '--max-messages', str(max_messages)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
            for w in range(count)]
        for process in self.processes:
            if process.stdout.readline().strip() != 'ready':
                raise RuntimeError('a publisher process did not start')

    def burst(self, receiver: str, level: int, rate: float, seconds: float
              ) -> Tuple[int, float]:
        """Publish ``rate`` messages/s in all for ``seconds``; return (sent, achieved rate)."""
        share = rate / len(self.processes)
        for process in self.processes:
            process.stdin.write(f'{receiver} {level} {share} {seconds}\n')
            process.stdin.flush()
        results = [json.loads(p.stdout.readline()) for p in self.processes]
        sent = sum(r['sent'] for r in results)
        return sent, sent / max(r['seconds'] for r in results)

    def close(self) -> None:
        for process in self.processes:
            process.stdin.close()
        for process in self.processes:
            process.wait(timeout=30.0)


def main(argv: Optional[List[str]] = None) -> None:
    """Run the levels against the baseline and the recorder and print the table."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--rates', default='5000,10000,20000,30000,40000',
                        help='target rates, messages per second in all (comma-separated)')
    parser.add_argument('--seconds', type=float, default=3.0, help='duration of each level')
    parser.add_argument('--publishers', type=int, default=3, help='publishing processes')
    parser.add_argument('--worker', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--levels', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--max-messages', type=int, help=argparse.SUPPRESS)
    parser.add_argument('--count', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        publisher_worker(args.worker, args.levels, args.max_messages)
        return
    if args.count is not None:
        counting_subscriber(args.count)
        return
    from fes_common.domains import DomainLease, isolated_ros_environment
    from fes_common.host import describe_machine
    from fes_common.processes import NodeProcess
    rates = [float(r) for r in args.rates.split(',')]
    print(f'machine: {describe_machine()}')
    print(f'load average at start: {" ".join(f"{v:.1f}" for v in os.getloadavg())}')
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    results: Dict[str, List[Tuple[float, float, int, int]]] = {r: [] for r in RECEIVERS}
    with tempfile.TemporaryDirectory() as tmp:
        directory = pathlib.Path(tmp)
        print(f'BagWriter alone (no DDS): {writer_rate(directory):,.0f} messages/s')
        baseline = subprocess.Popen(
            [sys.executable, '-m', 'fes_recording.bench_recorder', '--count', '/bench/baseline'],
            stdout=subprocess.PIPE, text=True, env=env)
        recorder_args = ['-p', f'output_dir:={directory}', '-p', 'session_name:=bench',
                         '-p', 'include_regex:=["/bench/recorder/.*"]',
                         '-p', 'discovery_period_s:=0.05']
        max_messages = int(max(rates) * args.seconds / args.publishers) + 1
        sent: Dict[Tuple[str, int], Tuple[int, float]] = {}
        cpu: Dict[Tuple[str, int], float] = {}
        with NodeProcess('fes_recording', 'recorder', env, recorder_args) as recorder:
            pids = {'baseline': baseline.pid, 'recorder': recorder.process.pid}
            workers = Workers(args.publishers, len(rates), max_messages, env)
            try:
                for level, rate in enumerate(rates):
                    for receiver in RECEIVERS:
                        before = cpu_seconds(pids[receiver])
                        sent[(receiver, level)] = workers.burst(receiver, level, rate,
                                                                args.seconds)
                        time.sleep(1.0)     # the receiver drains its queues
                        cpu[(receiver, level)] = cpu_seconds(pids[receiver]) - before
            finally:
                workers.close()
            recorder.stop(timeout_s=60.0)
        baseline.send_signal(signal.SIGINT)
        counted = {'baseline': json.loads(baseline.communicate(timeout=30.0)[0] or '{}'),
                   'recorder': recorded_counts(directory / 'bench.mcap')}
    lease.release()
    print(f'reliable JointState (~230 B), {args.publishers} publishing processes, '
          f'{args.seconds:.0f} s per level; the baseline first, then the recorder:')
    print(f'  {"receiver":9s} {"target/s":>9s} {"achieved/s":>10s} {"published":>9s} '
          f'{"received":>9s} {"dropped":>8s} {"CPU us/msg":>10s}')
    for level, rate in enumerate(rates):
        for receiver in RECEIVERS:
            count, achieved = sent[(receiver, level)]
            got = sum(n for name, n in counted[receiver].items()
                      if f'/level_{level}/' in name)
            results[receiver].append((rate, achieved, count, got))
            per = cpu[(receiver, level)] / got * 1e6 if got else float('nan')
            print(f'  {receiver:9s} {rate:9.0f} {achieved:10.0f} {count:9d} {got:9d} '
                  f'{count - got:8d} {per:10.1f}')
    for receiver in RECEIVERS:
        best = max((a for _, a, c, g in results[receiver] if g == c), default=0.0)
        print(f'{receiver}: highest rate received with zero drops: {best:,.0f} messages/s')
    print(f'load average at end: {" ".join(f"{v:.1f}" for v in os.getloadavg())}')


if __name__ == '__main__':
    main()
