"""
Benchmark: does publish() block after a subscriber is SIGKILLed? Two bare rclpy processes.

``./fes bench dds_stall [--kills 40] [--rounds 4] [--profile PATH]`` runs a publisher process
(reliable, transient-local depth 1, like ``stim/state``, at 1 kHz, with a Python thread that
ticks every 10 ms beside it) and starts and SIGKILLs a subscriber process ``--kills`` times. It
counts the publish() calls that blocked over 50 ms, the longest, and the longest gap of the
ticking thread (a publish that blocks holds the Python interpreter lock: no other thread of the
process runs meanwhile). With ``--profile`` the same runs again with that Fast DDS XML profile
(FASTRTPS_DEFAULT_PROFILES_FILE) in every process, in alternating rounds so both see the same
machine load. Prints the machine.
"""

import argparse
import os
import select
import signal
import subprocess
import sys
import threading
import time
from typing import Dict, List, Optional

from fes_common.host import describe_machine

BLOCKED_S = 0.05
STALL_S = 0.5          # the Fast DDS stall: 1 or 2 s (a loaded machine gives tens of ms)


def _qos():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def run_publisher(duration_s: float, period_s: float) -> None:
    """Publish for ``duration_s``; print the blocked publishes and the ticking thread's gaps."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64MultiArray
    stop = []
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.append(signum))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('dds_stall_publisher')
    publisher = node.create_publisher(Float64MultiArray, 'dds_stall', _qos())
    ticks = {'last': time.monotonic(), 'gap': 0.0}

    def tick() -> None:
        while True:
            now = time.monotonic()
            ticks['gap'] = max(ticks['gap'], now - ticks['last'])
            ticks['last'] = now
            time.sleep(0.01)
    threading.Thread(target=tick, daemon=True).start()
    msg = Float64MultiArray(data=[0.0] * 40)
    blocked: List[float] = []
    stalls = 0
    longest = 0.0
    count = 0
    end = time.monotonic() + duration_s
    print('ready', flush=True)
    while time.monotonic() < end and not stop:
        start = time.monotonic()
        publisher.publish(msg)
        took = time.monotonic() - start
        longest = max(longest, took)
        count += 1
        if took > BLOCKED_S:
            blocked.append(took)
        stalls += took > STALL_S
        time.sleep(period_s)
    print(f'RESULT {count} {len(blocked)} {stalls} {longest:.4f} {ticks["gap"]:.4f}',
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def run_subscriber() -> None:
    """Subscribe until killed; print 'receiving' at the first message."""
    import rclpy
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('dds_stall_subscriber')
    said = []

    def on_message(msg: object) -> None:
        if not said:
            said.append(True)
            print('receiving', flush=True)
    node.create_subscription(Float64MultiArray, 'dds_stall', on_message, _qos())
    rclpy.spin(node)


def wait_line(process: subprocess.Popen, timeout_s: float) -> str:
    """Return the next line the process prints, or '' after ``timeout_s``."""
    if select.select([process.stdout], [], [], timeout_s)[0]:
        return process.stdout.readline().strip()
    return ''


def one_round(env: Dict[str, str], kills: int, period_s: float) -> Dict[str, float]:
    """Run the publisher and kill ``kills`` subscribers; return its figures."""
    me = [sys.executable, '-m', 'fes_stimulator.bench_dds_stall']
    publisher = subprocess.Popen(me + ['--publisher', '--duration', '3600',
                                       '--period', str(period_s)],
                                 env=env, stdout=subprocess.PIPE, text=True)
    assert wait_line(publisher, 60.0) == 'ready'
    for _ in range(kills):
        subscriber = subprocess.Popen(me + ['--subscriber'], env=env, stdout=subprocess.PIPE,
                                      text=True)
        if wait_line(subscriber, 30.0) == 'receiving':   # after discovery, its first message
            time.sleep(0.3)
        subscriber.kill()
        subscriber.wait()
        time.sleep(0.3)
    publisher.terminate()
    result: Optional[str] = None
    for line in publisher.stdout:
        if line.startswith('RESULT'):
            result = line
    publisher.wait()
    if result is None:
        raise RuntimeError('the publisher printed no result')
    _, count, blocked, stalls, longest, gap = result.split()
    return {'publishes': int(count), 'blocked': int(blocked), 'stalls': int(stalls),
            'longest_s': float(longest), 'thread_gap_s': float(gap)}


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--kills', type=int, default=40, help='subscribers killed per setting')
    parser.add_argument('--rounds', type=int, default=4, help='alternating rounds per setting')
    parser.add_argument('--period', type=float, default=0.001, help='publish period, s')
    parser.add_argument('--profile', default=None, help='Fast DDS XML profile to compare')
    parser.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--subscriber', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--duration', type=float, default=10.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher:
        run_publisher(args.duration, args.period)
        return
    if args.subscriber:
        run_subscriber()
        return
    from fes_common.domains import DomainLease, isolated_ros_environment
    from fes_common.ros_env import shared_memory_profile
    lease = DomainLease()
    try:
        base = isolated_ros_environment(lease.domain_id)
        settings = {'default': dict(base)}
        settings['default']['FASTRTPS_DEFAULT_PROFILES_FILE'] = shared_memory_profile()
        if args.profile:
            settings['profile'] = dict(base, FASTRTPS_DEFAULT_PROFILES_FILE=os.path.abspath(
                args.profile))
        totals = {name: {'publishes': 0, 'blocked': 0, 'stalls': 0, 'longest_s': 0.0,
                         'thread_gap_s': 0.0} for name in settings}
        per_round = max(1, args.kills // args.rounds)
        for _ in range(args.rounds):
            for name, env in settings.items():
                figures = one_round(env, per_round, args.period)
                total = totals[name]
                total['publishes'] += figures['publishes']
                total['blocked'] += figures['blocked']
                total['stalls'] += figures['stalls']
                total['longest_s'] = max(total['longest_s'], figures['longest_s'])
                total['thread_gap_s'] = max(total['thread_gap_s'], figures['thread_gap_s'])
    finally:
        lease.release()
    print(f'machine: {describe_machine()}')
    print(f'ROS_AUTOMATIC_DISCOVERY_RANGE={base["ROS_AUTOMATIC_DISCOVERY_RANGE"]}, '
          f'publish every {args.period * 1e3:.1f} ms, {per_round * args.rounds} subscribers '
          f'SIGKILLed per setting, in {args.rounds} alternating rounds')
    for name, total in totals.items():
        label = 'shared-memory default' if name == 'default' else f'profile {args.profile}'
        print(f'{label}: {total["publishes"]} publishes, {total["blocked"]} blocked over '
              f'{BLOCKED_S * 1e3:.0f} ms, {total["stalls"]} over {STALL_S * 1e3:.0f} ms, '
              f'longest {total["longest_s"] * 1e3:.0f} ms, longest gap of a thread beside it '
              f'{total["thread_gap_s"] * 1e3:.0f} ms')


if __name__ == '__main__':
    main()
