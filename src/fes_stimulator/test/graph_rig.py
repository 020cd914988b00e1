"""
Helpers of the graph tests: start the emulator and the stimulator as processes, talk over DDS.

Not a test module (no test_ prefix): test_graph.py loads it by path (pytest runs in importlib
mode, where test directories are not on sys.path).
"""

import bisect
import json
import math
import pathlib
import threading
import time
from typing import Callable, Dict, List, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from fes_common.qos import COMMAND_QOS, deep_history, LATCHED_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, stop_all, wait_for
from fes_msgs.msg import Phase, StimulationCommand, StimulationPulses, StimulatorState
from fes_stimulator.phase_publisher import create_phase_publisher
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

STANDING = Phase.STANDING
MUSCLES = ['quadriceps_left', 'hamstrings_left', 'gluteal_left', 'none',
           'quadriceps_right', 'hamstrings_right', 'gluteal_right', 'none']
WIDTH_LIMITS = [320.0, 250.0, 250.0, 0.0, 300.0, 200.0, 180.0, 0.0]
CURRENT_LIMITS = [110.0, 100.0, 90.0, 0.0, 120.0, 80.0, 60.0, 0.0]
TIMEOUT_S = 15.0
CLIENT_NAME = 'stimulator_test_client'
# The fastest rises the stimulator allows (the device maximum in 0.1 s, either protocol).
FAST_RISE = {'envelope.max_rise_pulse_width_us_s': 5000.0,
             'envelope.max_rise_current_ma_s': 1260.0, 'envelope.max_rise_charge_nc_s': 630000.0}


def expected_output(width: List[float], current: List[float]) -> tuple:
    """Return what the envelope must deliver for a steady command (clamped, floored)."""
    out_w, out_c = [], []
    for w, c, wl, cl in zip(width, current, WIDTH_LIMITS, CURRENT_LIMITS):
        w = w if math.isfinite(w) else 0.0   # NaN and inf are replaced by zero
        c = c if math.isfinite(c) else 0.0
        w = float(int(min(max(w, 0.0), wl)))
        c = float(int(min(max(c, 0.0), cl)))
        out_w.append(w if c > 0 else 0.0)
        out_c.append(c if w > 0 else 0.0)
    return out_w, out_c


def _time_msg(seconds: float) -> Time:
    return Time(sec=int(seconds), nanosec=int(round((seconds % 1.0) * 1e9)) % 1000000000)


class TestClient(Node):
    """Publishes phase and commands (a 100 Hz timer), records state and deliveries."""

    def __init__(self, context: Context) -> None:
        super().__init__(CLIENT_NAME, context=context)
        self.command_pub = self.create_publisher(StimulationCommand, 'stim/command',
                                                 COMMAND_QOS)
        self.phase_pub, self.liveliness_timer = create_phase_publisher(self)
        self.states: List[StimulatorState] = []
        self.deliveries: List[StimulationPulses] = []
        self._lock = threading.Lock()
        # Deep queues: the tests read ``states`` and ``deliveries`` as whole traces, and a
        # stalled test process must not drop entries from them.
        self.create_subscription(StimulatorState, 'stim/state', self._on_state,
                                 deep_history(LATCHED_QOS))
        self.create_subscription(StimulationPulses, 'stim/delivered', self._on_delivered,
                                 deep_history(COMMAND_QOS))
        self.clients_by_name: Dict[str, object] = {}
        self.request: Optional[tuple] = None
        self.request_source: Optional[Callable[[], tuple]] = None
        self.sequence = 0
        self.phase = STANDING
        # Lockstep-like sim time: when ``sim_time`` is set, /clock advances ``clock_step_s``
        # (20 ms) every 10 ms.
        self.sim_time: Optional[float] = None
        self.clock_step_s = 0.02
        self.clock_running = False
        self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.timer = self.create_timer(0.01, self._publish_command)
        self.diagnostics: List[DiagnosticStatus] = []
        self.emulator_diagnostics: List[DiagnosticStatus] = []
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_state(self, msg: StimulatorState) -> None:
        with self._lock:
            self.states.append(msg)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self._lock:
            self.diagnostics += [s for s in msg.status if s.name == 'stimulator']
            self.emulator_diagnostics += [s for s in msg.status
                                          if s.name == 'stimulator_emulator']

    def emulator_counter(self, name: str) -> int:
        """Return a counter of the emulated device from its latest /diagnostics."""
        with self._lock:
            status = self.emulator_diagnostics[-1]
        return int(next(v.value for v in status.values if v.key == name))

    def _on_delivered(self, msg: StimulationPulses) -> None:
        with self._lock:
            self.deliveries.append(msg)

    @property
    def state(self) -> Optional[StimulatorState]:
        with self._lock:
            return self.states[-1] if self.states else None

    @property
    def delivered(self) -> Optional[StimulationPulses]:
        with self._lock:
            return self.deliveries[-1] if self.deliveries else None

    def publish_once(self, width: List[float], current: List[float]) -> None:
        """Stop the periodic commands and publish one last command (then silence)."""
        self.request = None
        self.request_source = None
        self.sequence += 1
        msg = StimulationCommand(source='test', phase=self.phase, sequence=self.sequence)
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pulse_width_us = [float(w) for w in width]
        msg.current_ma = [float(c) for c in current]
        self.command_pub.publish(msg)

    def publish_phase(self, phase: int) -> None:
        self.phase = phase
        self.phase_pub.publish(Phase(phase=phase, previous_phase=phase, reason='test'))

    def _publish_command(self) -> None:
        if self.sim_time is not None and self.clock_running:
            self.sim_time += self.clock_step_s
            self.clock_pub.publish(Clock(clock=_time_msg(self.sim_time)))
        if self.request_source is not None:
            self.request = self.request_source()
        if self.request is None:
            return
        width, current = self.request
        self.sequence += 1
        msg = StimulationCommand(source='test', phase=self.phase, sequence=self.sequence)
        msg.header.stamp = self.get_clock().now().to_msg() if self.sim_time is None \
            else _time_msg(self.sim_time)
        msg.pulse_width_us = [float(w) for w in width]
        msg.current_ma = [float(c) for c in current]
        self.command_pub.publish(msg)

    def trigger(self, name: str) -> Trigger.Response:
        client = self.clients_by_name.get(name)
        if client is None:
            client = self.create_client(Trigger, name)
            self.clients_by_name[name] = client
        assert client.wait_for_service(timeout_sec=TIMEOUT_S), name
        future = client.call_async(Trigger.Request())
        assert wait_for(future.done, TIMEOUT_S), name
        return future.result()

    def set_emulator(self, **values) -> None:
        client = AsyncParameterClient(self, 'stimulator_emulator')
        assert client.wait_for_services(timeout_sec=TIMEOUT_S)
        future = client.set_parameters([Parameter(f'fault.{k}', value=v)
                                        for k, v in values.items()])
        assert wait_for(future.done, TIMEOUT_S)
        assert all(r.successful for r in future.result().results)

    def mark(self) -> int:
        """Return the number of states received so far, for ``wait_seen``."""
        with self._lock:
            return len(self.states)

    def wait_seen(self, predicate, since: int, timeout_s: float = TIMEOUT_S) -> StimulatorState:
        """Wait until any state received after ``since`` matched (transient states)."""
        def seen() -> Optional[StimulatorState]:
            with self._lock:
                return next((s for s in self.states[since:] if predicate(s)), None)
        assert wait_for(lambda: seen() is not None, timeout_s), \
            f'no state matched; last: {self.state}'
        return seen()

    def wait_state(self, predicate, timeout_s: float = TIMEOUT_S) -> StimulatorState:
        assert wait_for(lambda: self.state is not None and predicate(self.state), timeout_s), \
            f'state never matched; last: {self.state}; diagnostics: {self.diagnostics[-1:]}'
        return self.state


class GraphRig:
    """The emulator and stimulator processes and the test client, always stopped."""

    def __init__(self, context: Context, env: Dict[str, str], tmp_path: pathlib.Path,
                 protocol: str, autostart: bool = True, sim_time: bool = False,
                 **overrides) -> None:
        self.link = f'/tmp/fes_stim_test_{env["ROS_DOMAIN_ID"]}_{time.monotonic_ns()}'
        self.tmp_path = tmp_path
        parameters = {
            'protocol': protocol, 'port': self.link, 'autostart': autostart,
            'channel_muscles': MUSCLES, 'max_pulse_width_us': WIDTH_LIMITS,
            'max_current_ma': CURRENT_LIMITS, **FAST_RISE,
            # The test client commands and sends the phase.
            'authority.controller_node': f'/{CLIENT_NAME}',
            'authority.supervisor_node': f'/{CLIENT_NAME}', 'command_max_age_s': 0.5,
            'timeout.command_timeout_s': 0.2, 'timeout.hold_s': 0.3, 'timeout.ramp_down_s': 1.0,
            'link.reconnect_backoff_max_s': 0.5,
            # A loaded 2-core CI machine can delay the emulator's answers well past the real
            # device's 100 ms; the fault tests inject delays beyond this.
            'link.ack_timeout_s': 1.0,
            'use_sim_time': sim_time,
        }
        parameters.update(overrides)
        params_file = tmp_path / 'stimulator.yaml'
        params_file.write_text(json.dumps({'stimulator': {'ros__parameters': parameters}}))
        self.processes: List[NodeProcess] = []
        self.processes.append(NodeProcess(
            'fes_stimulator', 'stimulator_emulator', env,
            ['-p', f'protocol:={protocol}', '-p', f'link:={self.link}',
             '-p', 'fault.disconnect_s:=1.0', '-p', f'use_sim_time:={str(sim_time).lower()}'],
            str(tmp_path / 'emulator.log')))
        assert wait_for(lambda: pathlib.Path(self.link).exists(), TIMEOUT_S), 'no pty link'
        self.processes.append(NodeProcess('fes_stimulator', 'stimulator', env,
                                          ['--params-file', str(params_file)],
                                          str(tmp_path / 'stimulator.log')))
        self.client = TestClient(context)
        self.executor = SpinningExecutor(context, [self.client])

    def __enter__(self) -> 'GraphRig':
        self.executor.__enter__()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.client.request = None
        self.client.request_source = None
        self.client.timer.cancel()
        self.executor.__exit__(*exc_info)
        stop_all(reversed(self.processes))
        self.client.destroy_node()

    def logs(self) -> str:
        return '\n'.join(p.read_text() for p in sorted(self.tmp_path.glob('*.log')))

    def wait_stimulating(self) -> StimulatorState:
        return self.client.wait_state(
            lambda s: s.device_state == StimulatorState.DEVICE_STIMULATING and s.armed)

    def settle(self, width: List[float], current: List[float]) -> tuple:
        """Command steadily until state and delivery show the expected output; return it."""
        expected = expected_output(width, current)
        self.client.request = (width, current)
        client = self.client
        assert wait_for(lambda: client.state is not None and client.delivered is not None
                        and (list(client.state.pulse_width_us), list(client.state.current_ma))
                        == expected
                        and (list(client.delivered.pulse_width_us),
                             list(client.delivered.current_ma)) == expected, TIMEOUT_S), \
            f'expected {expected}; state {client.state}; delivered {client.delivered}; ' \
            f'diagnostics {client.diagnostics[-1:]}'
        return expected


def stamp_s(msg: object) -> float:
    """Return a message's header stamp in seconds."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def false_zero_claims(states: List[StimulatorState],
                      deliveries: List[StimulationPulses]) -> List[str]:
    """
    Return every stim/state that claimed a confirmed zero while the device still delivered.

    The device's output at a state's stamp is that of its last delivery stamped before it (both
    stamped on the same system clock, the delivery when the device executed the packet).
    """
    ordered = sorted(deliveries, key=stamp_s)
    times = [stamp_s(d) for d in ordered]
    claims = []
    for state in states:
        if not state.output_confirmed or any(state.pulse_width_us):
            continue
        index = bisect.bisect_right(times, stamp_s(state)) - 1
        if index >= 0 and any(ordered[index].pulse_width_us):
            around = ', '.join(f'{times[i]:.3f}:{max(ordered[i].pulse_width_us):.0f}'
                               for i in range(max(0, index - 3), min(len(times), index + 4)))
            claims.append(f'state at {stamp_s(state):.3f} claims zero; device delivers '
                          f'{max(ordered[index].pulse_width_us):.0f} us since {times[index]:.3f} '
                          f'(deliveries {around})')
    return claims
