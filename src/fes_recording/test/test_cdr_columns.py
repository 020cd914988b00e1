"""
The columnar CDR decoder against independent decoders, in both CDR conventions.

Messages serialized by rclpy (whose buffers can run past their content: the typesupport's size
estimate) and by mcap_ros2 are decoded together by cdr_columns and one by one by rclpy's own
typesupport (``deserialize_message``); every field must be equal, NaN for NaN. Several layouts
in one topic (string and sequence lengths that change) are decoded in bulk or one by one.
"""

import math

from fes_msgs.msg import FootForce, Insoles, StimulatorState
from fes_recording import bag_reader
from fes_recording.cdr_columns import CdrError, decode_columns, MAX_LAYOUTS
from fes_recording.schemas import ros2msg_schema
from mcap_ros2._dynamic import serialize_dynamic
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

JOINT_FIELDS = ['header.stamp.sec', 'header.stamp.nanosec', 'header.frame_id', 'name',
                'position', 'velocity', 'effort']
STATE_FIELDS = ['device_state', 'envelope_state', 'armed', 'pulse_width_us', 'fault',
                'command_age_s', 'packets_sent', 'last_command_source']


def joint_state(i: int) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + i, 7 * i
    msg.header.frame_id = 'body' if i % 3 else 'b'
    joints = 6 if i % 5 else 4                     # a sample with fewer joints now and then
    msg.name = [f'joint_{j}' for j in range(joints)]
    msg.position = [0.1 * i + j for j in range(joints)]
    msg.velocity = [math.nan if i == 7 else -0.01 * i] * joints
    msg.effort = [] if i % 2 else [1.0]            # empty float64 sequence, then more fields
    return msg


def state(i: int) -> StimulatorState:
    return StimulatorState(device_state=i % 5, envelope_state=(i * 3) % 6, armed=bool(i % 2),
                           pulse_width_us=[float(i + c) for c in range(8)],
                           fault='' if i % 4 else f'fault {i}', command_age_s=i * 0.5,
                           packets_sent=i * 1000, last_command_source='pid' * (i % 3))


def field(message: object, path: str) -> object:
    for part in path.split('.'):
        message = getattr(message, part)
    return message


def assert_columns_equal(columns, messages, paths) -> None:
    for number, message in enumerate(messages):
        for path in paths:
            want, got = field(message, path), columns[path][number]
            if isinstance(want, str):
                assert got == want, (number, path)
            elif isinstance(want, (list, tuple)) and want and isinstance(want[0], str):
                assert tuple(got) == tuple(want), (number, path)
            else:
                assert np.array_equal(np.asarray(want, np.float64),
                                      np.asarray(got, np.float64), equal_nan=True), (number,
                                                                                     path)


def test_fast_cdr_messages_of_several_layouts() -> None:
    messages = [joint_state(i) for i in range(40)]
    data = [serialize_message(m) for m in messages]
    assert len({len(d) for d in data}) > 2
    columns = decode_columns(ros2msg_schema('sensor_msgs/msg/JointState'),
                             'sensor_msgs/msg/JointState', data, JOINT_FIELDS)
    decoded = [deserialize_message(d, JointState) for d in data]
    assert_columns_equal(columns, decoded, JOINT_FIELDS)
    assert_columns_equal(columns, messages, JOINT_FIELDS)
    assert isinstance(columns['header.stamp.sec'], np.ndarray)
    assert isinstance(columns['position'], list)     # 6 or 4 joints: a list of rows

    # An empty float64 sequence with fields after it (no alignment for no elements).
    insoles = [Insoles(left=FootForce(side='left', force_n=float(i),
                                      cell_forces_n=[] if i % 2 else [1.0, 2.0]),
                       right=FootForce(side='right', force_n=-float(i), cop_x_m=0.5 * i,
                                       cell_forces_n=[3.0])) for i in range(10)]
    paths = ['left.force_n', 'left.cell_forces_n', 'right.side', 'right.force_n',
             'right.cop_x_m', 'right.cell_forces_n']
    columns = decode_columns(ros2msg_schema('fes_msgs/msg/Insoles'), 'fes_msgs/msg/Insoles',
                             [serialize_message(m) for m in insoles], paths)
    assert_columns_equal(columns, insoles, paths)

    states = [state(i) for i in range(30)]
    columns = decode_columns(ros2msg_schema('fes_msgs/msg/StimulatorState'),
                             'fes_msgs/msg/StimulatorState',
                             [serialize_message(s) for s in states], STATE_FIELDS)
    assert_columns_equal(columns, states, STATE_FIELDS)
    assert columns['pulse_width_us'].shape == (30, 8)


def test_mcap_ros2_messages_decode_too() -> None:
    schema = ros2msg_schema('sensor_msgs/msg/JointState')
    encode = serialize_dynamic('sensor_msgs/msg/JointState', schema)['sensor_msgs/msg/JointState']
    messages = [joint_state(i) for i in range(12)]
    data = [encode({'header': {'stamp': {'sec': m.header.stamp.sec,
                                         'nanosec': m.header.stamp.nanosec},
                               'frame_id': m.header.frame_id},
                    'name': list(m.name), 'position': list(m.position),
                    'velocity': list(m.velocity), 'effort': list(m.effort)}) for m in messages]
    assert len(data[1]) < len(serialize_message(messages[1]))    # no slack after the end
    columns = decode_columns(schema, 'sensor_msgs/msg/JointState', data, JOINT_FIELDS)
    assert_columns_equal(columns, messages, JOINT_FIELDS)


def test_more_layouts_than_the_bulk_limit_are_walked_one_by_one() -> None:
    messages = [StimulatorState(fault='x' * i, device_state=i % 5)
                for i in range(MAX_LAYOUTS + 5)]
    columns = decode_columns(ros2msg_schema('fes_msgs/msg/StimulatorState'),
                             'fes_msgs/msg/StimulatorState',
                             [serialize_message(m) for m in messages], ['fault', 'device_state'])
    assert_columns_equal(columns, messages, ['fault', 'device_state'])


def test_bad_input_is_named() -> None:
    schema = ros2msg_schema('fes_msgs/msg/StimulatorState')
    data = serialize_message(state(3))
    with pytest.raises(CdrError, match='no field'):
        decode_columns(schema, 'fes_msgs/msg/StimulatorState', [data], ['no_such_field'])
    with pytest.raises(CdrError, match='is a message'):
        decode_columns(schema, 'fes_msgs/msg/StimulatorState', [data], ['header'])
    with pytest.raises(CdrError):
        decode_columns(schema, 'fes_msgs/msg/StimulatorState', [data[:-40]], ['fault'])
    with pytest.raises(CdrError, match='little-endian'):
        decode_columns(schema, 'fes_msgs/msg/StimulatorState', [b'\x00\x00' + data[2:]],
                       ['fault'])


def test_recorded_sessions_decode_as_rclpy_decodes_them() -> None:
    """
    Every fixture's replay topics, read in blocks, against an independent decoder.

    rclpy (the type support) where the recorded schema is today's definition; where the message
    has changed since the fixture was recorded (StimulatorState gained fields), rclpy cannot
    read the old bytes, and the mcap_ros2 decoder of the recorded schema is the reference.
    """
    import pathlib
    from fes_recording.replay.open_loop import FIELDS
    from fes_recording.schemas import import_message_class
    from fes_recording.cdr_columns import decode_stacks
    bags = sorted((pathlib.Path(__file__).resolve().parents[3] / 'bags').glob('sample_*.mcap'))
    for bag in bags:
        with bag_reader.Recording(str(bag)) as recording:
            channels = recording.channels()
            for key, paths in FIELDS.items():
                topic = '/' + key
                if topic not in channels:
                    continue
                info = channels[topic]
                block = recording.topic_blocks([topic])[topic]
                columns = decode_stacks(info.schema_text, info.type_name, block.count,
                                        block.stacks, paths)
                raw = list(recording.messages([topic]))
                assert block.log_ns.tolist() == [m.log_time_ns for m in raw]
                picked = list(range(0, len(raw), 23))
                if info.schema_text == ros2msg_schema(info.type_name):
                    cls = import_message_class(info.type_name)
                    decoded = [deserialize_message(raw[i].data, cls) for i in picked]
                else:
                    everything = [m for _, _, m in bag_reader.iter_decoded(str(bag), [topic])]
                    decoded = [everything[i] for i in picked]
                assert_columns_equal({p: [columns[p][i] for i in picked] for p in paths},
                                     decoded, paths)
