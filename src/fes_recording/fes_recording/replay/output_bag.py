"""The MCAP a replay writes: the recorded session with the recomputed commands beside it."""

from typing import Mapping, Sequence

from fes_recording import bag_reader, rosbag2_metadata
from fes_recording.bag_writer import BagWriter
from fes_recording.qos_metadata import profiles_from_yaml
from fes_recording.replay.open_loop import Command, command_fields
from fes_recording.schemas import ros2msg_schema
from mcap_ros2._dynamic import serialize_dynamic

COMMAND_TYPE = 'fes_msgs/msg/StimulationCommand'
RECORDED_PREFIX = '/recorded'


def write_replay_bag(source: str, destination: str, command_topic: str,
                     recomputed: Sequence[Command],
                     metadata: Mapping[str, Mapping[str, str]]) -> None:
    """
    Write ``destination``: every recorded topic, with ``command_topic`` renamed under /recorded.

    The recomputed commands take ``command_topic`` itself, so a viewer (Foxglove) or a second
    replay sees them where the graph's commands are, and the recorded ones beside them.
    """
    channels = bag_reader.read_channels(source)
    writer = BagWriter(destination, chunk_size_bytes=1024 * 1024, chunk_interval_s=3600.0)
    ids = {}
    for topic, info in channels.items():
        name = RECORDED_PREFIX + topic if topic == command_topic else topic
        qos = profiles_from_yaml(info.metadata.get('offered_qos_profiles', ''))
        ids[topic] = writer.add_channel(name, info.type_name, info.schema_text, qos,
                                        info.metadata.get('topic_type_hash', ''))
    for name, data in bag_reader.read_metadata(source).items():
        if name != rosbag2_metadata.RECORD_NAME:     # the writer records its own
            writer.add_metadata(name, data)
    for name, data in metadata.items():
        writer.add_metadata(name, data)
    for message in bag_reader.iter_raw(source):
        writer.write(ids[message.topic], message.log_time_ns, message.data,
                     message.publish_time_ns, message.sequence)
    recorded = channels.get(command_topic)
    schema = recorded.schema_text if recorded and recorded.schema_text else ros2msg_schema(
        COMMAND_TYPE)
    encode = serialize_dynamic(COMMAND_TYPE, schema)[COMMAND_TYPE]
    qos = profiles_from_yaml(recorded.metadata.get('offered_qos_profiles', '')) if recorded else []
    channel = writer.add_channel(command_topic, COMMAND_TYPE, schema, qos)
    for sequence, command in enumerate(recomputed, start=1):
        writer.write(channel, command.log_ns, encode(command_fields(command, sequence)))
    writer.close()
