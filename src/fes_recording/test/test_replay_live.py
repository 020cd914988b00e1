"""
The bag_player node: a recorded session published again on /clock time, as recorded.

A bag written here holds joint_states and stim/command offered latched (so that every message
reaches this test whenever it matches), insoles offered best-effort, and a recorded /clock that
must not be replayed; its log times carry the offset a recorder on sim time adds. The player
must publish every message with its recorded bytes, offer the recorded QoS, publish a /clock
that runs from the first to the last message's bag time (log time less the offset), and exit
with status 0 at the end.
"""

import pathlib
from typing import Dict, List

from fes_common.parameters import ParameterError
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import StimulationCommand
from fes_recording.bag_player_node import BagPlayerNode
from fes_recording.bag_reader import RawMessage
from fes_recording.bag_writer import BagWriter
from fes_recording.playback_clock import Playback
from fes_recording.schemas import ros2msg_schema
from mcap_ros2._dynamic import serialize_dynamic
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

T0_NS = 1_000_000_000_000          # bag time of the first message: 1000 s
PERIOD_NS = 50_000_000             # 20 Hz for 2 s of bag time
COUNT = 40
BOGUS_CLOCK_S = 99_999             # the recorded /clock value, never to be replayed
OFFSET_NS = 1_700_000_000 * 10**9  # what a recorder on sim time added to the log times


def profile(reliability: str, durability: str) -> Dict[str, object]:
    return {'history': 'unknown', 'depth': 0, 'reliability': reliability,
            'durability': durability, 'deadline_ns': 0, 'lifespan_ns': 0,
            'liveliness': 'automatic', 'liveliness_lease_duration_ns': 0,
            'avoid_ros_namespace_conventions': False}


def write_bag(path: pathlib.Path) -> None:
    writer = BagWriter(str(path))
    writer.add_metadata('session', {'clock': 'sim', 'log_time_offset_ns': str(OFFSET_NS)})
    channels, encoders = {}, {}
    for topic, type_name, qos in (
            ('/joint_states', 'sensor_msgs/msg/JointState',
             profile('reliable', 'transient_local')),
            ('/stim/command', 'fes_msgs/msg/StimulationCommand',
             profile('reliable', 'transient_local')),
            ('/insoles', 'fes_msgs/msg/Insoles', profile('best_effort', 'volatile')),
            ('/clock', 'rosgraph_msgs/msg/Clock', profile('reliable', 'volatile'))):
        schema = ros2msg_schema(type_name)
        encoders[topic] = serialize_dynamic(type_name, schema)[type_name]
        channels[topic] = writer.add_channel(topic, type_name, schema, [qos])
    for i in range(COUNT):
        bag_ns = T0_NS + i * PERIOD_NS
        log_ns = bag_ns + OFFSET_NS
        stamp = {'sec': bag_ns // 10**9, 'nanosec': bag_ns % 10**9}
        writer.write(channels['/joint_states'], log_ns, encoders['/joint_states']({
            'header': {'stamp': stamp, 'frame_id': 'body'}, 'name': ['knee_left'],
            'position': [0.01 * i], 'velocity': [0.5], 'effort': []}))
        writer.write(channels['/stim/command'], log_ns + 1000, encoders['/stim/command']({
            'header': {'stamp': stamp, 'frame_id': ''}, 'source': 'recorded', 'phase': 4,
            'sequence': i, 'pulse_width_us': [float(i)] * 8, 'current_ma': [110.0] * 8}))
        writer.write(channels['/clock'], log_ns, encoders['/clock'](
            {'clock': {'sec': BOGUS_CLOCK_S, 'nanosec': 0}}))
    writer.close()


@pytest.mark.graph
def test_player_publishes_the_bag_on_clock_time(rclpy_context, ros_env, tmp_path) -> None:
    bag = tmp_path / 'played.mcap'
    write_bag(bag)
    node = Node('player_listener', context=rclpy_context)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    joints: List[JointState] = []
    commands: List[StimulationCommand] = []
    clocks: List[int] = []
    node.create_subscription(JointState, 'joint_states', joints.append, latched)
    node.create_subscription(StimulationCommand, 'stim/command', commands.append, latched)
    node.create_subscription(
        Clock, '/clock', lambda m: clocks.append(m.clock.sec * 10**9 + m.clock.nanosec), 100)
    args = ['-p', f'bag:={bag}', '-p', 'rate:=5.0',
            '-p', 'wait_for_subscribers:=["/joint_states", "/stim/command"]']
    log = tmp_path / 'player.log'
    with SpinningExecutor(rclpy_context, [node]), \
            NodeProcess('fes_recording', 'bag_player', ros_env, args, log_path=str(log)) as player:
        assert wait_for(lambda: (len(joints) == COUNT and len(commands) == COUNT)
                        or player.process.poll() is not None, 20.0)
        assert len(joints) == COUNT and len(commands) == COUNT, log.read_text()
        assert wait_for(lambda: clocks and clocks[-1] >= T0_NS + (COUNT - 1) * PERIOD_NS,
                        20.0)
        offered = {topic: node.get_publishers_info_by_topic(topic)
                   for topic in ('/joint_states', '/insoles')}
        # At the end of the bag the player exits by itself, as ros2 bag play does.
        assert player.process.wait(timeout=20.0) == 0, log.read_text()
    assert 'finished: 80 messages' in log.read_text()
    assert [m.position[0] for m in joints] == [0.01 * i for i in range(COUNT)]
    assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in joints] == [
        T0_NS + i * PERIOD_NS for i in range(COUNT)]
    assert [m.sequence for m in commands] == list(range(COUNT))
    assert [float(m.pulse_width_us[3]) for m in commands] == [float(i) for i in range(COUNT)]
    # /clock is bag time: from the first message on, never backwards, never the recorded one.
    assert clocks[0] >= T0_NS and clocks[-1] >= T0_NS + (COUNT - 1) * PERIOD_NS
    assert clocks[-1] < OFFSET_NS       # the recorder's offset is taken off again
    assert all(b >= a for a, b in zip(clocks, clocks[1:]))
    assert all(c // 10**9 != BOGUS_CLOCK_S for c in clocks)
    # The player offers what the recorded publishers offered.
    (joints_qos,) = [p.qos_profile for p in offered['/joint_states']]
    assert joints_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert joints_qos.reliability == ReliabilityPolicy.RELIABLE
    (insoles_qos,) = [p.qos_profile for p in offered['/insoles']]
    assert insoles_qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert insoles_qos.durability == DurabilityPolicy.VOLATILE
    node.destroy_node()


def test_with_loop_the_player_starts_the_bag_again_until_stopped(rclpy_context, ros_env,
                                                                 tmp_path) -> None:
    bag = tmp_path / 'looped.mcap'
    write_bag(bag)
    node = Node('loop_listener', context=rclpy_context)
    positions: List[float] = []
    node.create_subscription(JointState, 'joint_states',
                             lambda m: positions.append(m.position[0]),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    args = ['-p', f'bag:={bag}', '-p', 'rate:=10.0', '-p', 'loop:=true',
            '-p', 'wait_for_subscribers:=["/joint_states"]']
    log = tmp_path / 'player.log'
    with SpinningExecutor(rclpy_context, [node]), \
            NodeProcess('fes_recording', 'bag_player', ros_env, args, log_path=str(log)) as player:
        assert wait_for(lambda: len(positions) >= 3 * COUNT or player.process.poll() is not None,
                        30.0), log.read_text()
        assert player.process.poll() is None, log.read_text()   # still playing
    # Each pass is the whole bag in order, then it starts again from the first message.
    passes = [positions[k:k + COUNT] for k in range(0, 2 * COUNT, COUNT)]
    assert passes == [[0.01 * i for i in range(COUNT)]] * 2, positions[:2 * COUNT]
    assert player.process.returncode == 0, log.read_text()   # stopped, not failed
    assert 'finished' not in log.read_text()
    node.destroy_node()


def test_missing_or_cut_bag_fails_at_start_saying_what_is_wrong(rclpy_context,
                                                                tmp_path) -> None:
    whole, cut = tmp_path / 'whole.mcap', tmp_path / 'cut.mcap'
    write_bag(whole)
    cut.write_bytes(whole.read_bytes()[:len(whole.read_bytes()) // 2])
    for bag, problem in ((tmp_path / 'nothing.mcap', 'does not exist'),
                         (cut, 'not finished')):
        with pytest.raises(ParameterError) as error:
            BagPlayerNode(context=rclpy_context,
                          parameter_overrides=[Parameter('bag', value=str(bag))])
        assert "parameter 'bag'" in str(error.value) and problem in str(error.value)
    assert f'python -m fes_recording.bag_reader {cut}' in str(error.value)


def raw(log_ns: int) -> RawMessage:
    return RawMessage('/t', 'std_msgs/msg/String', log_ns, log_ns, 0, b'')


def test_playback_releases_messages_when_bag_time_reaches_them() -> None:
    # Messages at bag times 1000.000, 1000.010 and 1000.030 s, played at twice real time.
    playback = Playback([raw(T0_NS), raw(T0_NS + 10_000_000), raw(T0_NS + 30_000_000)], 2.0)
    now, ready = playback.due(50.0)                  # the first call starts bag time at T0
    assert (now, [m.log_time_ns for m in ready]) == (T0_NS, [T0_NS])
    now, ready = playback.due(50.004)                # 4 ms of wall time = 8 ms of bag time
    assert now == T0_NS + 8_000_000 and ready == []
    now, ready = playback.due(50.015)                # 30 ms of bag time: both remaining
    assert [m.log_time_ns for m in ready] == [T0_NS + 10_000_000, T0_NS + 30_000_000]
    assert playback.finished and playback.published == 3
    with pytest.raises(ValueError):
        Playback([], 0.0)
