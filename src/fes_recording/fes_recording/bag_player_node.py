"""
The ``bag_player`` node: publish a recorded session's topics on ``/clock`` time.

The real graph can run on recorded data: with ``use_sim_time`` its nodes follow the ``/clock``
this node publishes (bag time, at ``rate`` times real time), and each recorded message is
published, as its recorded CDR bytes, with the QoS its publishers offered, when bag time reaches
its log time. A recorded ``/clock`` is not replayed (this node owns the clock); after the last
message the clock stands still at its log time.
"""

import time
from typing import Dict, List, Optional

from builtin_interfaces.msg import Time
from fes_common.node_main import run_node
from fes_common.parameters import (
    declare_bool, declare_float, declare_int, declare_string, declare_string_list,
    ParameterError)
from fes_recording import bag_reader
from fes_recording.playback_clock import Playback
from fes_recording.qos_metadata import profiles_from_yaml
from fes_recording.schemas import import_message_class
from fes_recording.topic_filter import TopicFilter
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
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

    def __init__(self) -> None:
        super().__init__('bag_player')
        self._bag = declare_string(self, 'bag', '', 'MCAP file to play (required)',
                                   read_only=True)
        self._rate = declare_float(self, 'rate', 1.0, 0.01, 1000.0,
                                   'Playback speed, times real time', read_only=True)
        period_s = declare_float(self, 'clock_period_s', 0.01, 0.001, 1.0,
                                 'Period of /clock and of the publishing timer, s',
                                 read_only=True)
        self._publish_clock = declare_bool(self, 'publish_clock', True,
                                           'Publish bag time on /clock', read_only=True)
        self._loop = declare_bool(self, 'loop', False, 'Start again at the end',
                                  read_only=True)
        depth = declare_int(self, 'queue_depth', 100, 1, 100000,
                            'Publisher queue depth (keep last)', read_only=True)
        include = declare_string_list(self, 'include_regex', [],
                                      'Play only topics matching one of these (empty: all)')
        exclude = declare_string_list(self, 'exclude_regex', ['/rosout', '/parameter_events'],
                                      'Never play topics matching one of these')
        if not self._bag:
            raise ParameterError('bag', 'the MCAP file to play is required')
        try:
            topic_filter = TopicFilter(include, exclude + ([CLOCK_TOPIC] if self._publish_clock
                                                           else []))
            channels = bag_reader.read_channels(self._bag)
        except ValueError as error:
            raise ParameterError('bag' if 'summary' in str(error) else 'include_regex',
                                 str(error)) from None
        except OSError as error:
            raise ParameterError('bag', f'cannot read {self._bag}: {error}') from None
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
        self._playback = self._new_playback()
        self.clock_ns = 0
        # Playback runs on wall time whatever use_sim_time says (this node makes the clock).
        self._timer = self.create_timer(period_s, self._tick,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'playing {self._bag} ({len(self._topic_publishers)} topics) '
                               f'at {self._rate} x real time')

    def _new_playback(self) -> Playback:
        return Playback(bag_reader.iter_raw(self._bag, topics=list(self._topic_publishers)),
                        self._rate)

    def _tick(self) -> None:
        """Publish bag time, then every message that became due."""
        ready = []
        if self._playback.finished and self._loop:
            self._playback = self._new_playback()
        if not self._playback.finished:
            self.clock_ns, ready = self._playback.due(time.monotonic())
            if self._playback.finished:
                self.get_logger().info(f'finished: {self._playback.published} messages')
        if self._clock_publisher is not None:
            # After the end, bag time stands still at the last message (and late joiners on
            # sim time still get a clock).
            stamp = Time(sec=self.clock_ns // 1_000_000_000,
                         nanosec=self.clock_ns % 1_000_000_000)
            self._clock_publisher.publish(ClockMessage(clock=stamp))
        for message in ready:
            self._topic_publishers[message.topic].publish(bytes(message.data))


def main(args: Optional[List[str]] = None) -> None:
    """Run the bag player until SIGINT/SIGTERM."""
    run_node(BagPlayerNode, args)


if __name__ == '__main__':
    main()
