"""
Who may command the stimulator, through the real nodes (the graph is the point here).

- Foreign publishers of stim/command (another node and source; the same source with a high
  sequence; a second process with the controller's node name): nothing changes on the wire, the
  alarm is raised, the genuine controller is never locked out.
- use_sim_time and the timing parameters cannot be set at run time, and a /clock at 10x wall
  time in a live session does not make the wire rise faster than the configured bound (measured
  on the device side: the emulator's deliveries, stamped with its wall clock).
- The supervisor's liveliness lost while stimulating: the alarm, the output held, not raised;
  and still watched after a phase refused while contested has been taken again.
"""

import pathlib
import subprocess
import sys
import time

from fes_common.testing import load_test_helper, wait_for
from fes_msgs.msg import StimulatorState
from fes_stimulator.phase_publisher import create_phase_publisher
import pytest
import rclpy.node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock

graph_rig = load_test_helper(__file__, 'graph_rig')
GraphRig = graph_rig.GraphRig
FOREIGN = str(pathlib.Path(__file__).with_name('foreign_publisher.py'))
WIDTH, CURRENT = [200.0] * 8, [50.0] * 8


def standing(rig) -> tuple:
    """Send phase STANDING, wait for the channel list, settle at WIDTH, CURRENT; return it."""
    rig.client.publish_phase(graph_rig.STANDING)
    rig.wait_stimulating()
    return rig.settle(WIDTH, CURRENT)


def assert_held(client, expected: tuple, mark: int, count: int, what: str) -> None:
    """
    Assert the deliveries since ``count`` never rose above ``expected`` and did not change.

    Unless this loaded test process itself fell silent (its 100 Hz commands stopped: the
    stimulator then holds and ramps down, as for any silent controller, which is not what is
    tested here): then lower deliveries are allowed, and said.
    """
    during = client.deliveries[count:]
    assert during, f'{what}: no delivery'
    above = [d for d in during if any(
        w > e for w, e in zip(list(d.pulse_width_us) + list(d.current_ma),
                              expected[0] + expected[1]))]
    assert not above, what
    silent = any(s.envelope_state in (StimulatorState.ENVELOPE_HOLDING,
                                      StimulatorState.ENVELOPE_RAMPING_DOWN)
                 for s in client.states[mark:])
    changed = [d for d in during if (list(d.pulse_width_us), list(d.current_ma)) != expected]
    assert silent or not changed, what
    if changed:
        print(f'{what}: the test process fell silent meanwhile ({len(changed)} lower '
              'deliveries)')


@pytest.mark.graph
def test_foreign_command_publishers_change_nothing_on_the_wire(rclpy_context, ros_env,
                                                               tmp_path) -> None:
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2') as rig:
        client = rig.client
        expected = standing(rig)
        strays = [
            ('stray_node', 'stray', 1),                           # another node and source
            ('stray_node', 'test', client.sequence + 1_000_000),  # the source, a high sequence
            (graph_rig.CLIENT_NAME, 'test', 1),                   # the controller's node name
        ]
        for node_name, source, first in strays:
            count, mark = len(client.deliveries), client.mark()
            rejected, received = client.state.commands_rejected, client.state.commands_received
            stray = subprocess.Popen([sys.executable, FOREIGN, node_name, source, str(first),
                                      '2.0'], env=ros_env, stdout=subprocess.PIPE, text=True)
            try:
                assert stray.stdout.readline().strip() == 'publishing'
                state = client.wait_seen(lambda s: 'stim/command' in s.authority_alarm, mark)
                assert state.foreign_publishers >= 1 and not state.output_may_rise
                assert stray.wait(15.0) == 0
            finally:
                stray.kill()
            client.wait_state(lambda s: s.authority_alarm == '' and s.output_may_rise)
            # The stray never raised anything.
            assert_held(client, expected, mark, count, f'{node_name}/{source}')
            # The genuine controller was not locked out: a new level is reached at once, and the
            # old one again.
            print(node_name, source, 'received', client.state.commands_received - received,
                  'rejected', client.state.commands_rejected - rejected)
            # Stray commands were refused (about 200 sent; a loaded machine delivers fewer).
            assert client.state.commands_rejected - rejected >= 20
            rig.settle([250.0] * 8, [60.0] * 8)
            rig.settle(WIDTH, CURRENT)


@pytest.mark.graph
def test_clock_parameters_are_read_only_and_a_fast_clock_is_ignored_live(rclpy_context,
                                                                         ros_env,
                                                                         tmp_path) -> None:
    rise = 500.0          # 0 -> 320 us in 0.6 s; on the node clock at 10x it would be 0.06 s
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2',
                  **{'envelope.max_rise_pulse_width_us_s': rise,
                     'envelope.max_rise_current_ma_s': 1260.0}) as rig:
        client = rig.client
        parameters = AsyncParameterClient(client, 'stimulator')
        assert parameters.wait_for_services(timeout_sec=graph_rig.TIMEOUT_S)
        for name, value in [('use_sim_time', True),
                            ('envelope.max_rise_pulse_width_us_s', 5000.0),
                            ('timeout.hold_s', 5.0), ('timeout.command_timeout_s', 5.0),
                            ('clock_stall_s', 10.0), ('update_period_s', 0.5)]:
            future = parameters.set_parameters([Parameter(name, value=value)])
            assert wait_for(future.done, graph_rig.TIMEOUT_S)
            result = future.result().results[0]
            assert not result.successful and 'read-only' in result.reason, name
        # /clock at 10x wall time, from well before the rise.
        sim = [time.time()]

        def tick_clock() -> None:
            sim[0] += 0.1
            client.clock_pub.publish(Clock(clock=graph_rig._time_msg(sim[0])))
        clock_timer = client.create_timer(0.01, tick_clock)
        try:
            client.publish_phase(graph_rig.STANDING)
            rig.wait_stimulating()
            rig.settle([0.0] * 8, [110.0] * 8)
            count = len(client.deliveries)
            rig.settle([320.0] * 8, [110.0] * 8)
        finally:
            clock_timer.cancel()
        rise_deliveries = [d for d in client.deliveries[count:] if d.pulse_width_us[0] > 0]
        first = rise_deliveries[0]
        top = next(d for d in rise_deliveries if d.pulse_width_us[0] >= 320.0)
        seconds = graph_rig.stamp_s(top) - graph_rig.stamp_s(first)
        print(f"0 -> 320 us on the wire in {seconds:.3f} s of the device's wall clock "
              f'(bound {rise} us/s: at least {(320.0 - first.pulse_width_us[0]) / rise:.3f} s)')
        # On the node clock (10x) it would take a tenth of the bound; half leaves room for an
        # emulator starved on a loaded machine, which reads (and stamps) packets in bursts.
        assert seconds >= (320.0 - first.pulse_width_us[0]) / rise / 2.0
        assert first.current_ma[0] <= 1260.0 * (first.pulse_width_us[0] / rise) + 2.0


@pytest.mark.graph
def test_a_lost_supervisor_is_an_alarm_and_the_output_is_held_not_raised(rclpy_context,
                                                                         ros_env,
                                                                         tmp_path) -> None:
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2') as rig:
        client = rig.client
        expected = standing(rig)
        client.wait_state(lambda s: s.supervisor_alive)
        mark, count = client.mark(), len(client.deliveries)
        lost_s = time.time()
        client.liveliness_timer.cancel()              # the supervisor hangs: no assertions
        state = client.wait_seen(lambda s: not s.supervisor_alive and
                                 'supervisor liveliness lost' in s.authority_alarm, mark)
        print(f'alarm on stim/state {graph_rig.stamp_s(state) - lost_s:.3f} s after the last '
              'liveliness assertion')
        client.request = ([300.0] * 8, [80.0] * 8)  # the controller asks for more
        time.sleep(0.5)
        # Held at what it was: neither raised nor cut.
        assert_held(client, expected, mark, count, 'supervisor lost')
        assert client.state.supervisor_alive is False and not client.state.output_may_rise


@pytest.mark.graph
def test_lifecycle_transitions_after_an_estop_keep_it_latched(rclpy_context, ros_env,
                                                              tmp_path) -> None:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2') as rig:
        client = rig.client
        standing(rig)
        change = client.create_client(ChangeState, 'stimulator/change_state')
        assert change.wait_for_service(timeout_sec=graph_rig.TIMEOUT_S)

        def transition(transition_id: int) -> None:
            future = change.call_async(ChangeState.Request(
                transition=Transition(id=transition_id)))
            assert wait_for(future.done, graph_rig.TIMEOUT_S) and future.result().success

        assert client.trigger('emergency_stop').success
        for steps in ([Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_ACTIVATE],
                      [Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP,
                       Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE]):
            for transition_id in steps:
                if transition_id == Transition.TRANSITION_ACTIVATE:   # only with the link up
                    client.wait_state(lambda s: s.device_state == StimulatorState.DEVICE_READY)
                transition(transition_id)
            count, received = len(client.deliveries), client.state.commands_received
            client.wait_state(lambda s: s.commands_received > received + 30)  # commands go on
            state = client.state
            assert state.envelope_state == StimulatorState.ENVELOPE_ESTOP and not state.armed
            assert all(not any(d.pulse_width_us) for d in client.deliveries[count:])
        assert client.trigger('stimulator/rearm').success
        rig.settle(WIDTH, CURRENT)


@pytest.mark.graph
def test_after_a_refused_phase_is_taken_again_the_supervisor_is_still_watched(rclpy_context,
                                                                              ros_env,
                                                                              tmp_path) -> None:
    # A second phase publisher (as when a supervisor is restarted beside a crashed one's
    # endpoints) makes the supervisor's phase refused; once it is gone the latched phase is
    # taken again. The stimulator must still see the supervisor's liveliness afterwards: it
    # sees it alive (the output may rise again), it notices a lapse and the return. (Re-creating
    # the liveliness subscription to take the phase again left it counting from the wrong
    # base: after a lapse and a return it never saw the supervisor alive again.)
    with GraphRig(rclpy_context, ros_env, tmp_path, 'sciencemode2') as rig:
        client = rig.client
        standing(rig)
        client.wait_state(lambda s: s.supervisor_alive)
        stray = rclpy.node.Node('stray_supervisor', context=rclpy_context)
        rig.executor.executor.add_node(stray)
        stray_pub, stray_timer = create_phase_publisher(stray)
        client.wait_state(lambda s: 'publishers of phase' in s.authority_alarm)
        refused = client.state.phases_refused
        client.publish_phase(graph_rig.STANDING)     # refused while contested
        client.wait_state(lambda s: s.phases_refused > refused)
        stray.destroy_timer(stray_timer)
        stray.destroy_publisher(stray_pub)
        rig.executor.executor.remove_node(stray)
        stray.destroy_node()
        # Taken again: alive, no alarm, and the output rises again.
        client.wait_state(lambda s: s.authority_alarm == '' and s.supervisor_alive
                          and s.output_may_rise)
        time.sleep(1.0)                              # the retake is done (and its reader gone)
        assert client.state.supervisor_alive and client.state.output_may_rise, client.state
        rig.settle([250.0] * 8, [60.0] * 8)
        # And a lapse of the supervisor is still noticed, and its return (a stalled supervisor
        # resuming).
        mark = client.mark()
        client.liveliness_timer.cancel()
        client.wait_seen(lambda s: not s.supervisor_alive and
                         'supervisor liveliness lost' in s.authority_alarm, mark)
        time.sleep(0.5)
        client.liveliness_timer.reset()
        client.wait_state(lambda s: s.supervisor_alive and s.authority_alarm == ''
                          and s.output_may_rise)
        rig.settle(WIDTH, CURRENT)
