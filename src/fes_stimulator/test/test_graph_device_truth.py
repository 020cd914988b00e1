"""
Device truth and the device I/O process, through the real nodes over a pty (both protocols).

What only the nodes can show: faults injected on the line between the real stimulator node (and
its guardian process) and the emulated device, judged on what the device delivers; the node's
executor blocked; the node process stopped and killed; invalid lifecycle requests. The logic
behind each is tested without ROS in test_device_truth.py and test_guardian.py.
"""

import os
import pathlib
import re
import signal
import threading
import time
from typing import List

from fes_common.testing import load_test_helper, NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import StimulatorState
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

graph_rig = load_test_helper(__file__, 'graph_rig')
GraphRig = graph_rig.GraphRig
PROTOCOLS = ['sciencemode1', 'sciencemode2']
WIDTH = [200.0] * 8
CURRENT = [50.0] * 8
ZERO = [0.0] * 8
# GraphRig's timing: timeout.command_timeout_s 0.2, hold_s 0.3, ramp_down_s 1.0.
TIMEOUT_S, HOLD_S, RAMP_S = 0.2, 0.3, 1.0


def first_zero_after(deliveries, t_s: float) -> float:
    """Return the stamp of the first all-zero delivery stamped after ``t_s``."""
    return min(graph_rig.stamp_s(d) for d in deliveries
               if graph_rig.stamp_s(d) >= t_s and not any(d.pulse_width_us))


@pytest.mark.graph
@pytest.mark.parametrize('protocol', PROTOCOLS)
def test_lost_stops_and_lowering_updates_are_repaired(
        rclpy_context, ros_env, tmp_path, protocol: str) -> None:
    """
    The first Stop after an e-stop dropped, then corrupted, on its way to the device.

    The device is not stimulating 1.5 s after the e-stop, and stim/state never claims zero while
    the device delivers. Then a dropped, and a refused, zero update followed by controller
    silence: the device is at zero within hold + ramp-down + 0.5 s.
    """
    with GraphRig(rclpy_context, ros_env, tmp_path, protocol) as rig:
        client = rig.client
        client.publish_phase(graph_rig.STANDING)
        rig.wait_stimulating()
        for fault in ('drop_commands', 'corrupt_commands'):
            rig.settle(WIDTH, CURRENT)
            client.set_emulator(command_kind='stop', **{fault: 1})
            requested = time.time()
            assert client.trigger('emergency_stop').success
            assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 5.0)
            assert first_zero_after(client.deliveries, requested) - requested < 1.5
            client.wait_state(lambda s: s.output_confirmed and not any(s.pulse_width_us))
            counter = {'drop_commands': 'commands_dropped',
                       'corrupt_commands': 'commands_corrupted'}[fault]
            assert wait_for(lambda: client.emulator_counter(counter) >= 1, 5.0)
            assert client.trigger('stimulator/rearm').success
        for fault in ('drop_commands', 'refuse_commands'):
            rig.settle(WIDTH, CURRENT)
            client.set_emulator(command_kind='zero_update', **{fault: 1})
            silent = time.time()
            client.publish_once(ZERO, CURRENT)       # the controller's last command: zero
            assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 5.0)
            assert first_zero_after(client.deliveries, silent) - silent < HOLD_S + RAMP_S + 0.5
            if protocol == 'sciencemode1' and fault == 'refuse_commands':
                # A RehaStim 1 refusal is an error ack: a device fault, Stop, re-arm needed.
                client.wait_state(lambda s: s.envelope_state == StimulatorState.ENVELOPE_FAULT)
            assert client.trigger('stimulator/rearm').success
        claims = graph_rig.false_zero_claims(client.states, client.deliveries)
        assert not claims, claims[:5]
        assert any(not s.output_confirmed for s in client.states)   # not vacuous


class Sleeper:
    """A timer callback injected into the stimulator node: it sleeps once, when asked."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds
        self.armed = threading.Event()
        self.slept: List[float] = []

    def __call__(self) -> None:
        if self.armed.is_set() and not self.slept:
            start = time.time()
            time.sleep(self.seconds)
            self.slept += [start, time.time()]


@pytest.mark.graph
def test_a_blocked_executor_holds_then_ramps_on_the_wire(rclpy_context, ros_env,
                                                         tmp_path) -> None:
    """
    The stimulator node's executor blocked for 3 s while stimulating.

    On the wire: hold, then the ramp-down as configured, no cut, and no watchdog reset of the
    RehaStim 2 (the guardian keeps it fed). The node runs in this process, with a sleeping timer
    callback injected into it; the emulator is a process. (ScienceMode1, with the same guardian
    logic: test_guardian.py::test_a_node_that_falls_silent_is_held_then_ramped_down_...)
    """
    protocol = 'sciencemode2'
    from fes_stimulator.stimulator_node import StimulatorNode
    link = f'/tmp/fes_stim_block_{ros_env["ROS_DOMAIN_ID"]}_{time.monotonic_ns()}'
    emulator = NodeProcess('fes_stimulator', 'stimulator_emulator', ros_env,
                           ['-p', f'protocol:={protocol}', '-p', f'link:={link}'],
                           str(tmp_path / 'emulator.log'))
    context = Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    client = graph_rig.TestClient(rclpy_context)
    sleeper = Sleeper(3.0)
    node = executor = thread = None
    try:
        assert wait_for(lambda: pathlib.Path(link).exists(), graph_rig.TIMEOUT_S)
        node = StimulatorNode(context=context, parameter_overrides=[
            Parameter('protocol', value=protocol), Parameter('port', value=link),
            Parameter('autostart', value=True),
            Parameter('channel_muscles', value=graph_rig.MUSCLES),
            Parameter('max_pulse_width_us', value=graph_rig.WIDTH_LIMITS),
            Parameter('max_current_ma', value=graph_rig.CURRENT_LIMITS),
            *[Parameter(name, value=value) for name, value in graph_rig.FAST_RISE.items()],
            Parameter('authority.controller_node', value=f'/{graph_rig.CLIENT_NAME}'),
            Parameter('authority.supervisor_node', value=f'/{graph_rig.CLIENT_NAME}'),
            Parameter('command_max_age_s', value=0.5), Parameter('link.ack_timeout_s', value=1.0),
            Parameter('timeout.command_timeout_s', value=TIMEOUT_S),
            Parameter('timeout.hold_s', value=HOLD_S), Parameter('timeout.ramp_down_s',
                                                                 value=RAMP_S)])
        node.create_timer(0.05, sleeper)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        thread = threading.Thread(target=executor.spin, daemon=True)
        thread.start()
        with SpinningExecutor(rclpy_context, [client]):
            client.publish_phase(graph_rig.STANDING)
            client.wait_state(lambda s: s.device_state == StimulatorState.DEVICE_STIMULATING
                              and s.armed)
            client.request = (WIDTH, CURRENT)
            expected = graph_rig.expected_output(WIDTH, CURRENT)[0]
            assert wait_for(lambda: client.delivered is not None and list(
                client.delivered.pulse_width_us) == expected, graph_rig.TIMEOUT_S)
            sleeper.armed.set()
            assert wait_for(lambda: len(sleeper.slept) == 2, 10.0)
            assert wait_for(lambda: list(client.delivered.pulse_width_us) == expected, 5.0)
            resets = client.emulator_counter('watchdog_resets')
            state = client.state
            client.request = None
        start, end = sleeper.slept
        window = [d for d in client.deliveries if start <= graph_rig.stamp_s(d) <= end]
        assert window, 'no delivery during the block'
        cuts = []
        for delivery in window:
            since = graph_rig.stamp_s(delivery) - start
            ramp = since - TIMEOUT_S - HOLD_S
            line = 200.0 if ramp <= 0 else 200.0 * max(0.0, 1.0 - ramp / RAMP_S)
            # Slack: the last command before the block may be up to 60 ms older than its start
            # (a loaded machine), plus the 10 us minimum-width rule and whole microseconds.
            low = 200.0 * max(0.0, 1.0 - (ramp + 0.06) / RAMP_S) - 11.0 if ramp > -0.06 \
                else 200.0
            if delivery.pulse_width_us[0] < low or delivery.pulse_width_us[0] > line + 2.0 + (
                    200.0 * 0.06 / RAMP_S if ramp > -0.06 else 0.0):
                cuts.append((round(since, 3), delivery.pulse_width_us[0], round(line, 1)))
        assert not cuts, cuts[:10]
        widths = [d.pulse_width_us[0] for d in window]
        assert len({w for w in widths if 0 < w < 200}) >= 10 and widths[-1] == 0.0
        assert resets == 0, 'the device watchdog reset during the block'
        assert state.envelope_state != StimulatorState.ENVELOPE_FAULT, state.fault
    finally:
        client.request = None
        client.timer.cancel()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
            thread.join(5.0)
        if node is not None:
            node.destroy_node()
        client.destroy_node()
        rclpy.try_shutdown(context=context)
        emulator.stop()


def guardian_pid(log: str) -> int:
    """Return the device I/O process id the stimulator logged at configure."""
    return int(re.findall(r'device I/O process (\d+)\)', log)[-1])


def wait_gone(pid: int, timeout_s: float) -> bool:
    """Wait until process ``pid`` has exited (it is not our child: poll /proc)."""
    def gone() -> bool:
        try:
            with open(f'/proc/{pid}/stat') as stat:
                return stat.read().split(') ')[1].startswith('Z')
        except OSError:
            return True
    return wait_for(gone, timeout_s)


@pytest.mark.graph
def test_sciencemode1_stimulator_process_stopped_or_killed_stops_the_device(
        rclpy_context, ros_env, tmp_path) -> None:
    """
    SIGSTOP of the stimulator process for 5 s, then SIGKILL, on ScienceMode1.

    Each time the emulated RehaStim 1 receives a Stop (after a short ramp) within 1 s.
    """
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode1') as rig:
        client = rig.client
        client.publish_phase(graph_rig.STANDING)
        rig.wait_stimulating()
        expected = rig.settle(WIDTH, CURRENT)
        stimulator = rig.processes[1].process
        guardian = guardian_pid(rig.logs())
        stopped = time.time()
        os.kill(stimulator.pid, signal.SIGSTOP)
        try:
            assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 3.0)
            assert first_zero_after(client.deliveries, stopped) - stopped < 1.0
            ramp = [d.pulse_width_us[0] for d in client.deliveries
                    if graph_rig.stamp_s(d) >= stopped]
            assert any(0 < w < expected[0][0] for w in ramp)         # a ramp, then Stop
            time.sleep(max(0.0, stopped + 5.0 - time.time()))
        finally:
            os.kill(stimulator.pid, signal.SIGCONT)
        state = client.wait_state(lambda s: s.envelope_state == StimulatorState.ENVELOPE_FAULT
                                  and 'stopped' in s.fault)
        assert list(client.delivered.pulse_width_us) == ZERO
        assert client.trigger('stimulator/rearm').success
        rig.settle(WIDTH, CURRENT)
        killed = time.time()
        stimulator.kill()
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 3.0)
        assert first_zero_after(client.deliveries, killed) - killed < 1.0
        assert wait_gone(guardian, 10.0), 'the guardian process outlived its node'
        assert state.device_state == StimulatorState.DEVICE_FAULT


PRIMARY_VALID = {'unconfigured': {1, 5}, 'inactive': {2, 3, 6}, 'active': {4, 7},
                 'finalized': set()}


@pytest.mark.graph
def test_invalid_lifecycle_transitions_are_refused_and_the_node_keeps_running(
        rclpy_context, ros_env, tmp_path) -> None:
    """
    Every transition id invalid in each primary state: success false.

    On the way, the lifecycle without autostart: unconfigured = no device I/O; inactive = link
    up, commands received and never executed; active = stimulating; deactivated = Stop.
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    ids = sorted({getattr(Transition, n) for n in dir(Transition)
                  if n.startswith('TRANSITION_') and isinstance(getattr(Transition, n), int)}
                 | {99, 255})
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2', autostart=False) as rig:
        client = rig.client
        client.publish_phase(graph_rig.STANDING)
        change = client.create_client(ChangeState, 'stimulator/change_state')
        get = client.create_client(GetState, 'stimulator/get_state')
        assert change.wait_for_service(timeout_sec=graph_rig.TIMEOUT_S)

        def call(service, request) -> object:
            future = service.call_async(request)
            assert wait_for(future.done, graph_rig.TIMEOUT_S)
            return future.result()

        def transition(transition_id: int) -> bool:
            return call(change, ChangeState.Request(
                transition=Transition(id=transition_id))).success

        def refuse_all_invalid(state: str) -> None:
            assert call(get, GetState.Request()).current_state.label == state
            for transition_id in ids:
                if transition_id not in PRIMARY_VALID[state]:
                    assert not transition(transition_id), (state, transition_id)
            assert rig.processes[1].process.poll() is None, 'the node died'
            assert call(get, GetState.Request()).current_state.label == state

        client.request = (WIDTH, CURRENT)
        assert client.wait_state(lambda s: True).device_state == \
            StimulatorState.DEVICE_DISCONNECTED
        refuse_all_invalid('unconfigured')
        assert transition(Transition.TRANSITION_CONFIGURE)
        ready = client.wait_state(lambda s: s.device_state == StimulatorState.DEVICE_READY)
        refuse_all_invalid('inactive')
        # Commands flow while inactive: received, never executed (nothing, or zero, delivered).
        client.wait_state(lambda s: s.commands_received > ready.commands_received + 20)
        assert client.delivered is None or list(client.delivered.pulse_width_us) == ZERO
        assert not client.state.armed
        assert transition(Transition.TRANSITION_ACTIVATE)
        expected = rig.settle(WIDTH, CURRENT)
        refuse_all_invalid('active')
        # Still stimulating normally: a new command level is delivered, no fault.
        rig.settle([150.0] * 8, CURRENT)
        assert client.state.envelope_state == StimulatorState.ENVELOPE_TRACKING
        assert expected != graph_rig.expected_output([150.0] * 8, CURRENT)
        assert transition(Transition.TRANSITION_DEACTIVATE)
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 5.0)
        client.wait_state(lambda s: s.device_state == StimulatorState.DEVICE_READY)
        assert transition(Transition.TRANSITION_ACTIVATE)
        rig.settle(WIDTH, CURRENT)
        assert transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
        assert wait_for(lambda: list(client.delivered.pulse_width_us) == ZERO, 5.0)
        refuse_all_invalid('finalized')
        assert "not valid in state 'active'" in rig.logs()
        # The same class of request to the parameter services: refused, the nodes live on.
        for node, name, value in (('stimulator', 'protocol', 'sciencemode1'),
                                  ('stimulator', 'timeout.hold_s', 5.0),
                                  ('stimulator_emulator', 'fault.command_kind', 'bogus')):
            parameters = AsyncParameterClient(client, node)
            assert parameters.wait_for_services(timeout_sec=graph_rig.TIMEOUT_S)
            future = parameters.set_parameters([Parameter(name, value=value)])
            assert wait_for(future.done, graph_rig.TIMEOUT_S)
            assert not future.result().results[0].successful, (node, name)
        assert all(p.process.poll() is None for p in rig.processes), 'a node died'
