"""
The ``recorder`` node: every topic of the graph to MCAP, as rosbag2 records it.

Topics are discovered on a timer (so late ones are recorded too) and subscribed raw, so the CDR
bytes reach the file exactly as published, with a QoS that matches every publisher. The MCAP
work (schemas, QoS metadata, chunks flushed for crash safety, the rosbag2 metadata record,
splitting by ``max_bag_duration`` or ``max_bag_size``) is in the rest of fes_recording.

Log times: on system time, the middleware's reception stamp (as rosbag2). On sim time, the node
clock; a simulation's clock starts at zero, so by default the wall-clock time at which the
recorder started (whole seconds) is added, recorded as ``log_time_offset_ns`` in the session
metadata (the bag player takes it off again for /clock). Header stamps are never changed.
"""

from array import array
from dataclasses import dataclass
import functools
import time
from typing import Callable, Dict, List, Optional, Set

from diagnostic_msgs.msg import DiagnosticArray
from fes_common import diagnostics
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.parameters import (
    declare_bool, declare_float, declare_int, declare_string, declare_string_list,
    ParameterError)
from fes_recording.bag_writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE_BYTES
from fes_recording.recording import MIN_SPLIT_SIZE_BYTES, NS_PER_S, RecordingWriter
from fes_recording.schemas import import_message_class, ros2msg_schema, SchemaError
from fes_recording.session_info import default_session_name, software_identity
from fes_recording.topic_filter import TopicFilter
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.client import Client
from rclpy.clock import Clock, ClockType
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.task import Future
import yaml


def qos_to_dict(qos: QoSProfile) -> Dict[str, object]:
    """Convert an rclpy QoS profile to the plain dict of recording.qos_metadata."""
    return {
        'history': qos.history.name.lower(), 'depth': qos.depth,
        'reliability': qos.reliability.name.lower(), 'durability': qos.durability.name.lower(),
        'deadline_ns': qos.deadline.nanoseconds, 'lifespan_ns': qos.lifespan.nanoseconds,
        'liveliness': qos.liveliness.name.lower(),
        'liveliness_lease_duration_ns': qos.liveliness_lease_duration.nanoseconds,
        'avoid_ros_namespace_conventions': qos.avoid_ros_namespace_conventions,
    }


def matching_qos(offered: List[QoSProfile], depth: int) -> QoSProfile:
    """
    Return a subscription QoS that connects to every offered profile and loses nothing.

    Reliable only if every publisher is (a reliable reader cannot match a best-effort writer);
    transient-local only if every publisher is (then latched state is recorded too); keep-last
    with a queue at least as deep as any publisher's.
    """
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max([depth] + [q.depth for q in offered]),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# A node whose parameter services do not answer within this is recorded without parameters.
PARAMETER_QUERY_TIMEOUT_S = 5.0


@dataclass
class ParameterQuery:
    """The parameter clients of the one node being asked for its parameters."""

    node: str
    lister: Client
    getter: Client
    started_s: float
    asked: bool = False
    done: bool = False


class ChannelCallback:
    """
    The raw-subscription callback of one channel (message and message info).

    Each executor wake-up costs far more than a message, so the callback also takes what else
    is already queued on its subscription (up to DRAIN_LIMIT), the way the executor takes one.
    """

    DRAIN_LIMIT = 1000

    def __init__(self, write: Callable[[bytes, dict], None]) -> None:
        self._write = write
        self.subscription: Optional[Subscription] = None

    def __call__(self, data: bytes, info: dict) -> None:
        write = self._write
        write(data, info)
        subscription = self.subscription
        if subscription is None:
            return
        handle, message_type = subscription.handle, subscription.msg_type
        with handle:
            for _ in range(self.DRAIN_LIMIT):
                taken = handle.take_message(message_type, True)
                if taken is None:
                    return
                write(taken[0], taken[1])


class RecorderNode(Node):
    """Discover, subscribe raw and write every accepted topic of the graph to one MCAP."""

    def __init__(self, **node_options: object) -> None:
        super().__init__('recorder', **node_options)
        output_dir = declare_string(self, 'output_dir', 'bags', 'Directory of the MCAP files',
                                    read_only=True)
        name = declare_string(self, 'session_name', '',
                              'File name without .mcap (empty: session_<UTC time>)',
                              read_only=True) or default_session_name()
        include = declare_string_list(self, 'include_regex', [],
                                      'Record only topics matching one of these (empty: all)')
        exclude = declare_string_list(self, 'exclude_regex', [],
                                      'Never record topics matching one of these')
        self._discovery_period_s = declare_float(
            self, 'discovery_period_s', 0.2, 0.01, 10.0,
            'How often the graph is polled for new topics, s', read_only=True)
        chunk_size = declare_int(self, 'chunk_size_bytes', DEFAULT_CHUNK_SIZE_BYTES, 256,
                                 64 * 1024 * 1024,
                                 'Message bytes per chunk, the most a crash loses', read_only=True)
        chunk_interval_s = declare_float(
            self, 'chunk_interval_s', 0.5, 0.01, 60.0,
            'Longest time a chunk stays open before it is written, s', read_only=True)
        compression = declare_string(self, 'compression', 'zstd', 'Chunk compression',
                                     choices=sorted(COMPRESSIONS), read_only=True)
        max_duration_s = declare_float(
            self, 'max_bag_duration', 0.0, 0.0, 1e7,
            'Split into a rosbag2 bag directory: longest file, s of log time (0: no split)',
            read_only=True)
        max_size = declare_int(
            self, 'max_bag_size', 0, 0, 1 << 50,
            f'Split into a rosbag2 bag directory: largest file, bytes (0: no split, else at '
            f'least {MIN_SPLIT_SIZE_BYTES})', read_only=True)
        from_wall_start = declare_bool(
            self, 'sim_time_from_wall_start', True,
            'On sim time, add the wall-clock start time to log times (tools show real dates)',
            read_only=True)
        self._queue_depth = declare_int(self, 'queue_depth', 1000, 1, 100000,
                                        'Subscription queue depth (keep last)', read_only=True)
        patient_file = declare_string(self, 'patient_profile_file', '',
                                      'Patient profile YAML recorded with the session')
        factory = declare_string(self, 'controller_factory', '',
                                 "Replay controller factory 'module:callable' (metadata)")
        controller_file = declare_string(self, 'controller_params_file', '',
                                         'Controller parameter file recorded for replay')
        try:
            self._filter = TopicFilter(include, exclude)
        except ValueError as error:
            raise ParameterError('include_regex/exclude_regex', str(error)) from None
        patient_text = _read_optional(patient_file, 'patient_profile_file')
        controller_text = _read_optional(controller_file, 'controller_params_file')
        if 0 < max_size < MIN_SPLIT_SIZE_BYTES:
            raise ParameterError('max_bag_size', f'{max_size} is below the smallest split size '
                                 f'({MIN_SPLIT_SIZE_BYTES} bytes); 0 means no split')
        self._writer = RecordingWriter(output_dir, name, max_duration_s, max_size, chunk_size,
                                       chunk_interval_s, compression)
        self.path = self._writer.path
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._log_offset_ns = (time.time_ns() // NS_PER_S * NS_PER_S
                               if self._sim_time and from_wall_start else 0)
        session = {
            'session_name': self.path.stem, 'recorder_node': self.get_fully_qualified_name(),
            'include_regex': yaml.safe_dump(include), 'exclude_regex': yaml.safe_dump(exclude),
            'chunk_size_bytes': str(chunk_size), 'chunk_interval_s': str(chunk_interval_s),
            'max_bag_duration': str(max_duration_s), 'max_bag_size': str(max_size),
            'clock': 'sim' if self._sim_time else 'system',
            'log_time_offset_ns': str(self._log_offset_ns)}
        session.update(software_identity())
        self._writer.add_metadata('session', session)
        if patient_file:
            self._writer.add_metadata('patient', {'file': patient_file,
                                                  'profile_yaml': patient_text})
        if factory or controller_file:
            self._writer.add_metadata('controller', {
                'factory': factory, 'params_file': controller_file,
                'parameters_yaml': controller_text})
        self._channels: Dict[str, int] = {}
        self._subscriptions_by_topic: Dict[str, object] = {}
        self._skipped: Set[str] = set()
        self._nodes_seen: Set[str] = set()
        self._nodes_to_query: List[str] = []
        self._query: Optional[ParameterQuery] = None
        # Wall-clock timers: on sim time, discovery and the crash-safety flush must not wait
        # for /clock (nor stop when the simulation pauses).
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery_timer = self.create_timer(self._discovery_period_s, self.discover,
                                                  clock=steady)
        self._flush_timer = self.create_timer(min(chunk_interval_s / 2.0, 0.1),
                                              self._on_flush_timer, clock=steady)
        self._files_reported = 1
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(diagnostics.PERIOD_S, self.publish_diagnostics, clock=steady)
        self.get_logger().info(f'recording to {self.path}')
        self.discover()

    def discover(self) -> None:
        """Subscribe to every new accepted topic that has a publisher; query new nodes."""
        for topic, types in self.get_topic_names_and_types():
            known = topic in self._channels or topic in self._skipped
            if known or not self._filter.accepts(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue            # QoS is known only once a publisher exists
            hashes = {str(p.topic_type_hash) for p in publishers
                      if p.topic_type_hash.version > 0}
            self._subscribe(topic, types, [p.qos_profile for p in publishers],
                            hashes.pop() if len(hashes) == 1 else '')
        self._query_new_nodes()

    def _subscribe(self, topic: str, types: List[str], offered: List[QoSProfile],
                   type_hash: str) -> None:
        """Register the channel and create its raw subscription."""
        type_name = types[0]
        if len(types) > 1:
            self.get_logger().warning(f'{topic} has several types {types}; recording {type_name}')
        try:
            message_class = import_message_class(type_name)
        except (ImportError, AttributeError, SchemaError) as error:
            self._skipped.add(topic)
            self.get_logger().error(f'not recording {topic}: no type {type_name}: {error}')
            return
        try:
            schema: Optional[str] = ros2msg_schema(type_name)
        except SchemaError as error:
            schema = None
            self.get_logger().warning(f'{topic}: no ros2msg schema ({error}); recorded schemaless')
        channel_id = self._writer.add_channel(topic, type_name, schema,
                                              [qos_to_dict(q) for q in offered], type_hash)
        self._channels[topic] = channel_id
        callback = ChannelCallback(functools.partial(self.on_message, channel_id))
        callback.subscription = self.create_subscription(
            message_class, topic, callback, matching_qos(offered, self._queue_depth), raw=True)
        self._subscriptions_by_topic[topic] = callback.subscription
        self.get_logger().info(f'recording {topic} ({type_name})')

    def on_message(self, channel_id: int, data: bytes, info: dict) -> None:
        """Write one raw message: log time = reception time, publish time = the sender's."""
        if self._writer.closed:
            return
        log_ns = (self.get_clock().now().nanoseconds + self._log_offset_ns if self._sim_time
                  else info.get('received_timestamp') or time.time_ns())
        self._writer.write(channel_id, log_ns, data, info.get('source_timestamp'))

    def _on_flush_timer(self) -> None:
        """Write chunks that are old enough; say when the recording went on in a new file."""
        self._writer.maybe_flush()
        if len(self._writer.files) != self._files_reported:
            self._files_reported = len(self._writer.files)
            self.get_logger().info(f'split: recording on in {self._writer.current_file}')

    def publish_diagnostics(self) -> None:
        """Publish what is being recorded where, and how much, on /diagnostics."""
        writer = self._writer
        if writer.closed:
            return
        level, message = diagnostics.OK, f'recording to {writer.current_file}'
        if self._skipped:
            level, message = diagnostics.WARN, f'not recording {", ".join(sorted(self._skipped))}'
        self._diagnostics.publish(diagnostics.diagnostic_array(
            self.get_clock().now().to_msg(), self.get_name(), level, message, {
                'file': writer.current_file, 'files': len(writer.files),
                'topics': len(self._channels), 'topics_not_recorded': len(self._skipped),
                'messages_written': writer.messages_written,
                'messages_pending': writer.pending_messages,
                'chunks_written': writer.chunks_flushed}))

    def _query_new_nodes(self) -> None:
        """
        Record each new node's parameters, asking one node at a time (asynchronously).

        One at a time: every client is a DDS writer and reader that all participants must
        discover; creating the clients of a dozen nodes at once (a graph starting) stalled the
        graph's publishers long enough to lose messages.
        """
        for name, namespace in self.get_node_names_and_namespaces():
            fqn = namespace.rstrip('/') + '/' + name
            if fqn != self.get_fully_qualified_name() and fqn not in self._nodes_seen:
                self._nodes_seen.add(fqn)
                self._nodes_to_query.append(fqn)
        if self._query is None:
            if not self._nodes_to_query:
                return
            fqn = self._nodes_to_query.pop(0)
            self._query = ParameterQuery(
                fqn, self.create_client(ListParameters, f'{fqn}/list_parameters'),
                self.create_client(GetParameters, f'{fqn}/get_parameters'), time.monotonic())
        query = self._query
        if time.monotonic() - query.started_s > PARAMETER_QUERY_TIMEOUT_S:
            self.get_logger().warning(
                f'parameters of {query.node} not recorded: its parameter services did not '
                f'answer within {PARAMETER_QUERY_TIMEOUT_S:.0f} s')
            self._end_query(query)
        elif not query.asked and query.lister.service_is_ready() and \
                query.getter.service_is_ready():
            query.asked = True
            future = query.lister.call_async(ListParameters.Request())
            future.add_done_callback(lambda f, q=query: self._on_parameter_names(q, f))

    def _on_parameter_names(self, query: ParameterQuery, future: Future) -> None:
        """Request the values of the listed parameters."""
        result = future.result()
        if result is None or query.done:
            self._end_query(query)
            return
        names = list(result.result.names)
        future = query.getter.call_async(GetParameters.Request(names=names))
        future.add_done_callback(
            lambda f, q=query, ns=names: self._on_parameter_values(q, ns, f))

    def _on_parameter_values(self, query: ParameterQuery, names: List[str],
                             future: Future) -> None:
        """Record a node's parameters as a ros__parameters YAML metadata record."""
        result = future.result()
        self._end_query(query)
        if result is None or self._writer.closed:
            return
        values = {}
        for name, value in zip(names, result.values):
            python_value = parameter_value_to_python(value)
            # Array parameters come back as array.array or lists; YAML wants lists.
            is_array = isinstance(python_value, (array, list, tuple))
            values[name] = list(python_value) if is_array else python_value
        text = yaml.safe_dump({query.node: {'ros__parameters': values}}, sort_keys=True)
        self._writer.add_metadata(f'parameters:{query.node}',
                                  {'node': query.node, 'parameters_yaml': text})

    def _end_query(self, query: ParameterQuery) -> None:
        """Destroy the query's clients (each one costs every executor wait); allow the next."""
        if query.done:
            return              # already ended (timed out before its answer came)
        query.done = True
        self.destroy_client(query.lister)
        self.destroy_client(query.getter)
        self._query = None      # only the current query is ever not done

    def destroy_node(self) -> None:
        """Finish the file (last chunk, summary, footer) before the node goes away."""
        if not self._writer.closed:
            self._writer.close()
            self.get_logger().info(
                f'{self.path}: {self._writer.messages_written} messages on '
                f'{len(self._channels)} topics, {self._writer.chunks_flushed} chunks')
        super().destroy_node()


def _read_optional(path: str, parameter: str) -> str:
    """Return a file's text, '' for no path; a missing file fails with the parameter's name."""
    if not path:
        return ''
    try:
        with open(path) as handle:
            return handle.read()
    except OSError as error:
        raise ParameterError(parameter, f'cannot read {path}: {error.strerror}') from None


def main(args: Optional[List[str]] = None) -> None:
    """Run the recorder until SIGINT/SIGTERM, then finish the file."""
    run_node(RecorderNode, args)


if __name__ == '__main__':
    main()
