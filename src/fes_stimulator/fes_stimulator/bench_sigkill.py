"""
Benchmark: 50 subscribers of the stimulator's topics SIGKILLed while it stimulates at 100 Hz.

``./fes bench stim_sigkill [--kills 50] [--protocol sciencemode2] [--profile PATH]`` runs the
real ``stimulator`` node as a process (production timing, config/stimulator/channels.yaml) on an
emulated device served in this process on a pty (no ROS in the device, so what it sees is the
wire itself), a commander process publishing phase STANDING and a steady command every 10 ms
(and recording the gaps between the stimulator's ``stim/state`` messages: its executor's
stalls), and ``--kills`` times a bare rclpy process subscribing to ``stim/state`` and
``/diagnostics``, SIGKILLed once it receives them. It prints the largest gap between packets
reaching the device, the device's watchdog resets, the deliveries below the commanded output
(the guardian's silence bound acting: a hold, then a ramp) and the cuts (to zero at once), and
the stimulator's longest stim/state gap. With ``--profile`` every process uses that Fast DDS XML
profile (FASTRTPS_DEFAULT_PROFILES_FILE; the stack's default is the UDP-loopback one);
``--profile none`` forces Fast DDS's shared-memory default.
"""

import argparse
import json
import os
import pathlib
import select
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from fes_common.contract import PROTOCOLS
from fes_common.host import describe_machine
from fes_stimulator.pty_device import PtyDevice

PERIOD_S = 0.01
WIDTH_US = 200.0
CURRENT_MA = 60.0
CONFIG = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'stimulator' / 'channels.yaml'


def run_commander(duration_s: float) -> None:
    """Publish phase and a steady command at 100 Hz; print the longest stim/state gap."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from diagnostic_msgs.msg import DiagnosticArray
    from fes_common.qos import COMMAND_QOS, LATCHED_QOS
    from fes_msgs.msg import Phase, StimulationCommand, StimulatorState
    from fes_stimulator.phase_publisher import create_phase_publisher
    stop = []
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.append(signum))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('stim_sigkill_commander')
    commands = node.create_publisher(StimulationCommand, 'stim/command', COMMAND_QOS)
    phase, _ = create_phase_publisher(node)
    phase.publish(Phase(phase=Phase.STANDING, previous_phase=Phase.STANDING, reason='bench'))
    gaps = {'last': None, 'longest': 0.0, 'over_200ms': 0}
    sequence = [0]
    faults: List[str] = []
    io = {'wait_ms': 0.0, 'work_ms': 0.0, 'scheduler': ''}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'stimulator':
                values = {v.key: v.value for v in status.values}
                io['wait_ms'] = max(io['wait_ms'], float(values.get('io_longest_wait_ms', 0)))
                io['work_ms'] = max(io['work_ms'], float(values.get('io_longest_work_ms', 0)))
                io['scheduler'] = values.get('io_scheduler', '')

    def on_state(msg: StimulatorState) -> None:
        now = time.monotonic()
        if msg.fault and (not faults or faults[-1] != msg.fault):
            faults.append(msg.fault)
        if gaps['last'] is not None and msg.armed:
            gap = now - gaps['last']
            gaps['longest'] = max(gaps['longest'], gap)
            gaps['over_200ms'] += gap > 0.2
        gaps['last'] = now

    def publish() -> None:
        sequence[0] += 1
        msg = StimulationCommand(source='bench', phase=Phase.STANDING, sequence=sequence[0])
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pulse_width_us = [WIDTH_US] * 8
        msg.current_ma = [CURRENT_MA] * 8
        commands.publish(msg)
    node.create_subscription(StimulatorState, 'stim/state', on_state, LATCHED_QOS)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    node.create_timer(PERIOD_S, publish)
    end = time.monotonic() + duration_s
    while time.monotonic() < end and not stop:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(f'STATE_GAPS {gaps["longest"]:.4f} {gaps["over_200ms"]}', flush=True)
    print(f'IO {io["wait_ms"]:.1f} {io["work_ms"]:.1f} {io["scheduler"]}', flush=True)
    for fault in faults:
        print(f'FAULT {fault}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def run_victim() -> None:
    """Subscribe to the stimulator's topics until killed; print 'receiving' once they arrive."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from fes_common.qos import LATCHED_QOS
    from fes_msgs.msg import StimulatorState
    rclpy.init()
    node = rclpy.create_node('stim_sigkill_victim')
    said = []

    def on_state(msg: object) -> None:
        if not said:
            said.append(True)
            print('receiving', flush=True)
    node.create_subscription(StimulatorState, 'stim/state', on_state, LATCHED_QOS)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda msg: None, 10)
    rclpy.spin(node)


def environment(profile: Optional[str]) -> Dict[str, str]:
    """Return the environment of every process of the run (its own domain)."""
    from fes_common.domains import DomainLease, isolated_ros_environment
    from fes_common.ros_env import shared_memory_profile
    environment.lease = DomainLease()
    env = isolated_ros_environment(environment.lease.domain_id)
    if profile == 'none':
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = shared_memory_profile()
    elif profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = os.path.abspath(profile)
    return env


def run_device(protocol: str, link: str, priority: int) -> None:
    """Serve the emulated device until SIGTERM; then print what it saw (JSON, one line)."""
    stop = []
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.append(signum))
    device = PtyDevice(protocol, link, priority)
    print('ready', flush=True)
    while not stop:
        time.sleep(0.05)
    device.close()
    print(json.dumps({'times': [t for t, _, _ in device.deliveries],
                      'widths': [d.pulse_width_us[0] for _, _, d in device.deliveries],
                      'resets': device.resets,
                      'longest_loop_s': device.longest_loop_s,
                      'scheduler': device.scheduler}), flush=True)


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--kills', type=int, default=50)
    parser.add_argument('--protocol', default='sciencemode2',
                        choices=PROTOCOLS)
    parser.add_argument('--profile', default=None,
                        help="Fast DDS XML profile for every process ('none': shared memory)")
    parser.add_argument('--realtime', type=int, default=None,
                        help='SCHED_FIFO priority of the guardian and of the emulated device '
                        "(default: the config's for the guardian, none for the device)")
    parser.add_argument('--commander', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--victim', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--device', default=None, help=argparse.SUPPRESS)
    parser.add_argument('--duration', type=float, default=10.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.commander:
        run_commander(args.duration)
        return
    if args.victim:
        run_victim()
        return
    if args.device:
        run_device(args.protocol, args.device, args.realtime or 0)
        return
    from fes_common.processes import NodeProcess
    env = environment(args.profile)
    link = str(pathlib.Path(tempfile.gettempdir()) / f'fes_stim_sigkill_{os.getpid()}')
    me = [sys.executable, '-m', 'fes_stimulator.bench_sigkill']
    # The emulated device in a process of its own: nothing of this one (forks, reads) stalls it.
    device = subprocess.Popen(me + ['--device', link, '--protocol', args.protocol,
                                    '--realtime', str(args.realtime or 0)],
                              stdout=subprocess.PIPE, text=True)
    assert device.stdout.readline().strip() == 'ready'
    log = pathlib.Path(tempfile.gettempdir()) / f'fes_stim_sigkill_{os.getpid()}.log'
    stimulator = NodeProcess('fes_stimulator', 'stimulator', env,
                             ['--params-file', str(CONFIG), '-p', f'protocol:={args.protocol}',
                              '-p', f'port:={link}', '-p', 'autostart:=true',
                              '-p', f'max_pulse_width_us:={[WIDTH_US] * 8}',
                              '-p', f'max_current_ma:={[CURRENT_MA] * 8}',
                              # The commander commands and sends the phase.
                              '-p', 'authority.controller_node:=/stim_sigkill_commander',
                              '-p', 'authority.supervisor_node:=/stim_sigkill_commander']
                             + ([] if args.realtime is None else
                                ['-p', f'guardian.realtime_priority:={args.realtime}']),
                             str(log))
    commander = subprocess.Popen(me + ['--commander', '--duration', '3600'],
                                 env=env, stdout=subprocess.PIPE, text=True)
    kills = 0
    start = end = time.monotonic()
    try:
        time.sleep(5.0)          # the link up, the channel list started, commands flowing
        start = time.monotonic()
        for _ in range(args.kills):
            victim = subprocess.Popen(me + ['--victim'], env=env, stdout=subprocess.PIPE,
                                      text=True)
            if select.select([victim.stdout], [], [], 30.0)[0] and \
                    victim.stdout.readline().strip() == 'receiving':
                time.sleep(0.2)
                kills += 1
            victim.kill()
            victim.wait()
            time.sleep(0.3)
        end = time.monotonic()
        time.sleep(1.0)
    finally:
        commander.terminate()
        state_gaps = ''
        io_line = ['IO', 'nan', 'nan', '?']
        faults = []
        for line in commander.stdout:
            if line.startswith('STATE_GAPS'):
                state_gaps = line
            elif line.startswith('IO '):
                io_line = line.split(maxsplit=3)
            elif line.startswith('FAULT '):
                faults.append(line[len('FAULT '):].strip())
        commander.wait()
        stimulator.stop()
        device.terminate()
        seen = json.loads(device.stdout.read().strip().splitlines()[-1])
        device.wait()
        environment.lease.release()
    window = [(t, w) for t, w in zip(seen['times'], seen['widths']) if start <= t <= end]
    times = [t for t, _ in window]
    widths = [w for _, w in window]
    gaps = [b - a for a, b in zip(times, times[1:])] or [float('nan')]
    below = sum(1 for w in widths if 0 < w < WIDTH_US)
    cuts = [round(t - start, 2) for (t, a), (_, b) in zip(window, window[1:])
            if a > 0.5 * WIDTH_US and b == 0]
    longest_state, over = (state_gaps.split()[1:] + ['nan', '?'])[:2]
    print(f'machine: {describe_machine()}')
    print(f'{args.protocol}, commands at 100 Hz, {kills} subscribers of stim/state and '
          f'/diagnostics SIGKILLed over {end - start:.0f} s, Fast DDS profile: '
          f'{env.get("FASTRTPS_DEFAULT_PROFILES_FILE") or "none (shared memory)"}')
    print(f'device: {len(times)} packets, largest gap between packets '
          f'{max(gaps) * 1e3:.1f} ms, watchdog resets '
          f'{sum(1 for t in seen["resets"] if start <= t <= end + 1.0)}, deliveries below the '
          f'command {below} (of {sum(1 for w in widths if w > 0)} stimulating), cuts '
          f'{len(cuts)}{" at " + str(cuts[:10]) + " s" if cuts else ""}; the emulated '
          f'device ({seen["scheduler"]}) longest stall {seen["longest_loop_s"] * 1e3:.0f} ms')
    print(f'stimulator node: longest gap between stim/state messages '
          f'{float(longest_state) * 1e3:.0f} ms, {over} gaps over 200 ms (stalls of its '
          f'executor); faults latched: {len(faults)}{": " if faults else ""}{"; ".join(faults)}')
    print(f'guardian ({io_line[3].strip()}): longest wait between two turns of its loop '
          f'{io_line[1]} ms, of which outside its select() {io_line[2]} ms')


if __name__ == '__main__':
    main()
