"""
``./fes bench recorder``: recorder throughput, the highest message rate it records with no drop.

A publisher in this process sends sensor_msgs/JointState (six joints, about 200 bytes of CDR)
at stepped target rates, each on a topic of its own, to the real ``recorder`` executable (its
default queue depth and chunking); after the recorder has finished its file, each level's
messages in the file are counted. Prints, per level, the achieved publishing rate, what was
recorded and what was dropped, the highest rate with zero drops, and the machine. Also the raw
MCAP writing rate of BagWriter alone (no DDS). Figures are noisy on a shared machine.
"""

import argparse
import pathlib
import tempfile
import time
from typing import Dict

from fes_common.domains import DomainLease
from fes_common.domains import isolated_ros_environment
from fes_common.host import describe_machine
from fes_common.processes import NodeProcess
from fes_common.spinning import wait_for
from fes_recording import bag_reader
from fes_recording.bag_writer import BagWriter, DEFAULT_CHUNK_SIZE_BYTES
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

JOINTS = ['hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right']
PROBE = 'probe'


def joint_state(sequence: int, frame: str = 'bench') -> JointState:
    """Return a six-joint sample whose stamp carries its sequence number."""
    msg = JointState()
    msg.header.stamp.sec = sequence // 1000
    msg.header.stamp.nanosec = (sequence % 1000) * 1_000_000
    msg.header.frame_id = frame
    msg.name = JOINTS
    msg.position = [0.1 * j + 1e-6 * sequence for j in range(6)]
    msg.velocity = [0.01 * j for j in range(6)]
    return msg


def count_recorded(path: str, probes: bool = False) -> Dict[str, int]:
    """Count the bench (or probe) messages per topic in a finished or unfinished file."""
    counts: Dict[str, int] = {}
    with bag_reader.snapshot(path) as copy:
        for topic, _, msg in bag_reader.iter_decoded(copy) if copy else ():
            if topic.startswith('/bench/') and (msg.header.frame_id == PROBE) == probes:
                counts[topic] = counts.get(topic, 0) + 1
    return counts


def publish_at(publisher: object, rate_hz: float, duration_s: float, first: int) -> tuple:
    """Publish at ``rate_hz`` in 1 ms batches for ``duration_s``; return (count, achieved Hz)."""
    total = int(rate_hz * duration_s)
    start = time.perf_counter()
    sent = 0
    while sent < total:
        due = min(total, int((time.perf_counter() - start) * rate_hz) + 1)
        while sent < due:
            publisher.publish(joint_state(first + sent))
            sent += 1
        time.sleep(0.0005)
    return sent, sent / (time.perf_counter() - start)


def writer_rate(directory: pathlib.Path, count: int = 50_000) -> float:
    """Return messages per second that BagWriter alone writes (about 200-byte messages)."""
    from rclpy.serialization import serialize_message
    data = serialize_message(joint_state(1))
    writer = BagWriter(str(directory / 'writer.mcap'))
    channel = writer.add_channel('/bench', 'sensor_msgs/msg/JointState', None, [])
    start = time.perf_counter()
    for i in range(count):
        writer.write(channel, i, data)
    writer.close()
    return count / (time.perf_counter() - start)


def main() -> None:
    """Run the levels and print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--rates', default='500,1000,2000,4000,8000,16000',
                        help='target rates, messages per second (comma-separated)')
    parser.add_argument('--seconds', type=float, default=2.0, help='duration of each level')
    parser.add_argument('--reliability', choices=('reliable', 'best_effort'),
                        default='reliable')
    args = parser.parse_args()
    rates = [float(r) for r in args.rates.split(',')]
    print(f'machine: {describe_machine()}')
    lease = DomainLease()
    env = isolated_ros_environment(lease.domain_id)
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                     reliability=(ReliabilityPolicy.RELIABLE if args.reliability == 'reliable'
                                  else ReliabilityPolicy.BEST_EFFORT),
                     durability=DurabilityPolicy.VOLATILE)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        directory = pathlib.Path(tmp)
        print(f'BagWriter alone (no DDS, zstd chunks of {DEFAULT_CHUNK_SIZE_BYTES // 1024} KiB): '
              f'{writer_rate(directory):,.0f} messages/s')
        node = Node('bench_publisher', context=context)
        topics = [f'/bench/level_{i}' for i in range(len(rates))]
        publishers = [node.create_publisher(JointState, t, qos) for t in topics]
        path = directory / 'bench.mcap'
        recorder_args = ['-p', f'output_dir:={directory}', '-p', 'session_name:=bench',
                         '-p', 'include_regex:=["/bench/.*"]', '-p', 'discovery_period_s:=0.05']
        with NodeProcess('fes_recording', 'recorder', env, recorder_args) as recorder:
            ready = wait_for(lambda: [p.publish(joint_state(0, PROBE)) for p in publishers]
                             and len(count_recorded(str(path), probes=True)) == len(topics),
                             30.0, poll_s=0.2)
            if not ready:
                raise RuntimeError('the recorder did not subscribe to every level')
            for topic, publisher, rate in zip(topics, publishers, rates):
                sent, achieved = publish_at(publisher, rate, args.seconds, 1)
                results.append((topic, rate, sent, achieved))
            # Let the recorder drain its queues: wait until the counts stop growing.
            last: Dict[str, int] = {}

            def settled() -> bool:
                nonlocal last
                now = count_recorded(str(path))
                done = now == last
                last = now
                return done
            wait_for(settled, 60.0, poll_s=1.0)
            recorder.stop(timeout_s=30.0)
        recorded = count_recorded(str(path))
        node.destroy_node()
    rclpy.try_shutdown(context=context)
    lease.release()
    print(f'recorder, {args.reliability} JointState (~200 B), {args.seconds:.0f} s per level:')
    print('  target/s  achieved/s  published  recorded  dropped')
    best = 0.0
    for topic, rate, sent, achieved in results:
        got = recorded.get(topic, 0)
        print(f'  {rate:8.0f}  {achieved:10.0f}  {sent:9d}  {got:8d}  {sent - got:7d}')
        if got == sent:
            best = max(best, achieved)
    print(f'highest rate recorded with zero drops: {best:,.0f} messages/s')


if __name__ == '__main__':
    main()
