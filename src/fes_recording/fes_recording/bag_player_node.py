"""
The ``bag_player`` node: publish a recorded session's topics on ``/clock`` time.

The real graph can run on recorded data: with ``use_sim_time`` its nodes follow the ``/clock``
this node publishes (bag time, at ``rate`` times real time), and each recorded message is
published, as its recorded CDR bytes, with the QoS its publishers offered, when bag time reaches
its log time. A recorded ``/clock`` is not replayed (this node owns the clock). Bag time is the
log time less the recording's ``log_time_offset_ns`` (the recorder adds one on sim time), so it
is the recorded graph's own clock. Playing starts at once, or once each topic of
``wait_for_subscribers`` has a subscriber (a graph being started beside the player; latched
topics reach late subscribers only while the player lives). After the last message the player
waits (at most ``end_wait_s``) for reliable subscribers to acknowledge everything, and exits,
as ``ros2 bag play`` does; with ``loop`` it starts again instead. The bag is an MCAP file or a
rosbag2 bag directory; one that is cut or damaged stops the player with what is wrong and the
recovery command.
"""

import time
from typing import Dict, Iterator, List, Optional

from builtin_interfaces.msg import Time
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.parameters import (
    declare_bool, declare_float, declare_int, declare_string, declare_string_list,
    ParameterError)
from fes_recording import bag_reader
from fes_recording.bag_reader import BagError, RawMessage
from fes_recording.playback_clock import Playback
from fes_recording.qos_metadata import profiles_from_yaml
from fes_recording.schemas import import_message_class
from fes_recording.topic_filter import TopicFilter
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMessage

CLOCK_TOPIC = '/clock'


def replay_qos(profiles: List[Dict[str, object]], depth: int) -> QoSProfile:
    """
    Return the QoS to publish a recorded topic with: what its publishers offered.

    Reliable or transient-local only if every recorded publisher was (so every subscriber that
    matched the original publishers matches the player); the depth is not carried by
    discovery, so it is the player's own.
    """
    reliable = bool(profiles) and all(p['reliability'] == 'reliable' for p in profiles)
    latched = bool(profiles) and all(p['durability'] == 'transient_local' for p in profiles)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class BagPlayerNode(Node):
    """Publish a bag's messages on bag time, and bag time on /clock."""

    def __init__(self, **node_options: object) -> None:
        super().__init__('bag_player', **node_options)
        self._bag = declare_string(self, 'bag', '', 'MCAP file to play (required)',
                                   read_only=True)
        self._rate = declare_float(self, 'rate', 1.0, 0.01, 1000.0,
                                   'Playback speed, times real time', read_only=True)
        period_s = declare_float(self, 'clock_period_s', 0.01, 0.001, 1.0,
                                 'Period of /clock and of the publishing timer, s',
                                 read_only=True)
        self._publish_clock = declare_bool(self, 'publish_clock', True,
                                           'Publish bag time on /clock', read_only=True)
        self._loop = declare_bool(self, 'loop', False,
                                  'Start again at the end (else exit at the end)',
                                  read_only=True)
        self._end_wait_s = declare_float(
            self, 'end_wait_s', 2.0, 0.0, 60.0,
            'At the end, longest wait for reliable subscribers to acknowledge, s',
            read_only=True)
        depth = declare_int(self, 'queue_depth', 100, 1, 100000,
                            'Publisher queue depth (keep last)', read_only=True)
        include = declare_string_list(self, 'include_regex', [],
                                      'Play only topics matching one of these (empty: all)')
        exclude = declare_string_list(self, 'exclude_regex', ['/rosout', '/parameter_events'],
                                      'Never play topics matching one of these')
        self._wait_for = declare_string_list(
            self, 'wait_for_subscribers', [],
            'Start playing once each of these topics has a subscriber (empty: at once)',
            read_only=True)
        if not self._bag:
            raise ParameterError('bag', 'the MCAP file to play is required')
        try:
            topic_filter = TopicFilter(include, exclude + ([CLOCK_TOPIC] if self._publish_clock
                                                           else []))
        except ValueError as error:
            raise ParameterError('include_regex', str(error)) from None
        try:
            with bag_reader.Recording(self._bag) as recording:
                channels = recording.channels()
                session = recording.metadata().get('session', {})
        except BagError as error:
            raise ParameterError('bag', str(error)) from None
        except OSError as error:
            raise ParameterError('bag', f'cannot read {self._bag}: {error}') from None
        self._offset_ns = int(session.get('log_time_offset_ns', '0') or 0)
        self._topic_publishers = {}
        for topic, info in channels.items():
            if not topic_filter.accepts(topic):
                continue
            try:
                message_class = import_message_class(info.type_name)
            except (ImportError, AttributeError, LookupError) as error:
                self.get_logger().error(f'not playing {topic}: no type {info.type_name}: {error}')
                continue
            qos = replay_qos(profiles_from_yaml(info.metadata.get('offered_qos_profiles', '')),
                             depth)
            self._topic_publishers[topic] = self.create_publisher(message_class, topic, qos)
        self._clock_publisher = (self.create_publisher(ClockMessage, CLOCK_TOPIC, 10)
                                 if self._publish_clock else None)
        unknown = [t for t in self._wait_for if t not in self._topic_publishers]
        if unknown:
            raise ParameterError('wait_for_subscribers', f'{unknown} are not played topics '
                                 f'(played: {sorted(self._topic_publishers)})')
        self._playback = self._new_playback()
        self.clock_ns = 0
        # Playback runs on wall time whatever use_sim_time says (this node makes the clock).
        self._timer = self.create_timer(period_s, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'playing {self._bag} ({len(self._topic_publishers)} topics) '
                               f'at {self._rate} x real time')

    def _new_playback(self) -> Playback:
        return Playback(self._messages(), self._rate)

    def _messages(self) -> Iterator[RawMessage]:
        """Yield the messages to play, on bag time (log time less the recorder's offset)."""
        for message in bag_reader.iter_raw(self._bag, topics=list(self._topic_publishers)):
            yield message._replace(log_time_ns=message.log_time_ns - self._offset_ns)

    def _subscribed(self) -> bool:
        """Return whether every topic the player waits for has a subscriber now."""
        waiting = [t for t in self._wait_for
                   if self._topic_publishers[t].get_subscription_count() == 0]
        if waiting:
            self.get_logger().info(f'waiting for subscribers of {waiting}',
                                   throttle_duration_sec=5.0)
        else:
            self._wait_for = []
        return not waiting

    def _tick(self) -> None:
        """Publish bag time, then every message that became due; at the end, loop or exit."""
        if self._wait_for and not self._subscribed():
            return
        try:
            if self._playback.finished and self._loop:
                self._playback = self._new_playback()
            ready = []
            if not self._playback.finished:
                self.clock_ns, ready = self._playback.due(time.monotonic())
        except BagError as error:
            self.get_logger().error(f'stopped: {error}')
            raise SystemExit(1) from None
        if self._clock_publisher is not None:
            stamp = Time(sec=self.clock_ns // 1_000_000_000,
                         nanosec=self.clock_ns % 1_000_000_000)
            self._clock_publisher.publish(ClockMessage(clock=stamp))
        for message in ready:
            self._topic_publishers[message.topic].publish(bytes(message.data))
        if self._playback.finished and not self._loop:
            self._finish()

    def _finish(self) -> None:
        """Let reliable subscribers take the last messages, then end the process (exit 0)."""
        deadline = time.monotonic() + self._end_wait_s
        for publisher in list(self._topic_publishers.values()) + [self._clock_publisher]:
            left = deadline - time.monotonic()
            if publisher is not None and left > 0.0:
                publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        self.get_logger().info(f'finished: {self._playback.published} messages')
        # Ends rclpy.spin in fes_common.node_main.run_node, which then shuts down cleanly.
        raise SystemExit(0)


def main(args: Optional[List[str]] = None) -> None:
    """Run the bag player until SIGINT/SIGTERM."""
    run_node(BagPlayerNode, args)


if __name__ == '__main__':
    main()
