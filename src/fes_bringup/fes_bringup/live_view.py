"""
The ``live_view`` node: the session, live in Foxglove, over the Foxglove WebSocket protocol.

Serves on ws://127.0.0.1:<port> (loopback only: nobody on the clinic network can watch or
connect) with the foxglove-sdk server, every message JSON-encoded:

* ``/live/joints``: every joint angle and angular velocity of ``joint_states``, in deg and deg/s
  (``knee_left_deg``, ``knee_left_velocity_deg_s``, ...), as paper 002's figures show them;
* ``/live/stimulation``: what the stimulator delivers after its envelope (``stim/state``): pulse
  width and current per channel, and ``<muscle>_us`` per muscle of the channel map;
* ``/live/phase``: the supervisor's phase, by name, with its reason;
* ``/live/hand_forces``: the force in each support handle, N;
* ``/robot_description``: the patient model's URDF (the plant's, with shapes to see), and
  ``/tf``: a foxglove.FrameTransforms of every joint from ``pose_topic``.

The phase and the URDF are sent again every ``latched_period_s``, so that a viewer that connects
later sees them. The layout docs/foxglove/session_layout.json shows a session as paper 002's
figures do.
"""

import json
import math
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from fes_bringup import graph, patient_scene
from fes_common import diagnostics
from fes_common.contract import DEFAULT_CHANNEL_MUSCLES, NO_MUSCLE, NUM_CHANNELS, phase_name
from fes_common.contract import SIDES
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.parameters import declare_float, declare_int, declare_string
from fes_common.parameters import declare_string_list, ParameterError
from fes_common.qos import LATCHED_QOS, SENSOR_QOS
from fes_msgs.msg import Phase, StimulatorState
from fes_plant_sim.patient import load_named, ProfileError
from fes_plant_sim.plant import Plant
import foxglove
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState

# Loopback only (see the module docstring); not a parameter on purpose.
HOST = '127.0.0.1'

TIME_SCHEMA = {'type': 'object', 'properties': {'sec': {'type': 'integer'},
                                                'nsec': {'type': 'integer'}}}
VECTOR_SCHEMA = {'type': 'object', 'properties': {axis: {'type': 'number'} for axis in 'xyz'}}
QUATERNION_SCHEMA = {'type': 'object', 'properties': {axis: {'type': 'number'}
                                                      for axis in 'xyzw'}}
FRAME_TRANSFORMS_SCHEMA = {
    'type': 'object',
    'properties': {'transforms': {'type': 'array', 'items': {
        'type': 'object',
        'properties': {'timestamp': TIME_SCHEMA, 'parent_frame_id': {'type': 'string'},
                       'child_frame_id': {'type': 'string'}, 'translation': VECTOR_SCHEMA,
                       'rotation': QUATERNION_SCHEMA}}}}}


def stamp(nanoseconds: int) -> Dict[str, int]:
    """Return a Foxglove JSON timestamp."""
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def stamp_ns(header: object) -> int:
    """Return a std_msgs/Header's stamp in nanoseconds."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def joints_message(msg: JointState) -> Dict[str, object]:
    """Return ``/live/joints``: each angle in deg and each velocity in deg/s, by joint name."""
    out: Dict[str, object] = {'timestamp': stamp(stamp_ns(msg.header))}
    for index, name in enumerate(msg.name):
        if index < len(msg.position):
            out[f'{name}_deg'] = math.degrees(msg.position[index])
        if index < len(msg.velocity):
            out[f'{name}_velocity_deg_s'] = math.degrees(msg.velocity[index])
    return out


def stimulation_message(msg: StimulatorState, muscles: List[str]) -> Dict[str, object]:
    """Return ``/live/stimulation``: what is delivered per channel, and per muscle."""
    widths = [float(value) for value in msg.pulse_width_us]
    out: Dict[str, object] = {
        'timestamp': stamp(stamp_ns(msg.header)), 'pulse_width_us': widths,
        'current_ma': [float(value) for value in msg.current_ma],
        'device_state': int(msg.device_state), 'envelope_state': int(msg.envelope_state),
        'armed': bool(msg.armed), 'fault': msg.fault}
    for muscle, width in zip(muscles, widths):
        if muscle != NO_MUSCLE:
            out[f'{muscle}_us'] = width
    return out


def phase_message(msg: Phase, nanoseconds: int) -> Dict[str, object]:
    """Return ``/live/phase``: the phase by number and name, the previous one and the reason."""
    return {'timestamp': stamp(nanoseconds), 'phase': int(msg.phase),
            'name': phase_name(msg.phase), 'previous': phase_name(msg.previous_phase),
            'reason': msg.reason}


def transforms_message(transforms: List[patient_scene.Transform], root: str,
                       nanoseconds: int) -> Dict[str, object]:
    """Return ``/tf`` (foxglove.FrameTransforms): the root in the world frame, then every joint."""
    time = stamp(nanoseconds)
    placed = list(transforms)
    if root != patient_scene.WORLD_FRAME:   # a model rooted in 'world' already places itself
        placed.insert(0, patient_scene.Transform(patient_scene.WORLD_FRAME, root,
                                                 (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    return {'transforms': [
        {'timestamp': time, 'parent_frame_id': t.parent, 'child_frame_id': t.child,
         'translation': dict(zip('xyz', t.translation)),
         'rotation': dict(zip('xyzw', t.rotation))} for t in placed]}


def encode(message: object) -> bytes:
    """
    Return ``message`` as JSON, with every NaN or infinite number as null.

    A sensor fault can put NaN in a reading; JSON has no NaN, and a viewer would drop the whole
    message (and with it the valid values beside it).
    """
    def clean(value: object) -> object:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {key: clean(item) for key, item in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(item) for item in value]
        return value
    return json.dumps(clean(message), allow_nan=False).encode()


def json_channel(context: foxglove.Context, topic: str, schema_name: str,
                 schema: Dict[str, object]) -> foxglove.Channel:
    """Return a JSON channel of ``context`` with a named JSON schema."""
    return foxglove.Channel(topic, message_encoding='json', context=context,
                            schema=foxglove.Schema(name=schema_name, encoding='jsonschema',
                                                   data=json.dumps(schema).encode()))


class LiveViewNode(Node):
    """Forward the session's topics to Foxglove clients; serve the patient model."""

    def __init__(self) -> None:
        super().__init__('live_view')
        port = declare_int(self, 'port', graph.LIVE_VIEW_PORT, 0, 65535,
                           f'TCP port of the WebSocket server on {HOST} (0: any free port)',
                           read_only=True)
        profile_name = declare_string(self, 'profile', graph.GraphOptions().patient,
                                      'patient profile whose model is drawn: a name in '
                                      'config/patients or a YAML path', read_only=True)
        pose_topic = declare_string(self, 'pose_topic', 'joint_states',
                                    'joint positions that pose the model (plant/truth/body_pose '
                                    'in simulation)', read_only=True)
        self.muscles = declare_string_list(self, 'channel_muscles',
                                           list(DEFAULT_CHANNEL_MUSCLES),
                                           'muscle per stimulation channel (or none)',
                                           length=NUM_CHANNELS, read_only=True)
        period = declare_float(self, 'latched_period_s', 1.0, 0.1, 10.0,
                               'how often the phase and the model are sent again, s',
                               read_only=True)
        try:
            urdf = Plant(load_named(profile_name)).urdf
        except ProfileError as error:
            raise ParameterError('profile', str(error)) from None
        self.joints = patient_scene.parse_joints(urdf)
        self.root = patient_scene.root_link(urdf)
        self.description = {'data': patient_scene.with_visuals(urdf)}
        self.foxglove_context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name='fes_ros live view', host=HOST, port=port,
                                                context=self.foxglove_context)
        except RuntimeError as error:
            raise ParameterError('port', f'cannot serve on {HOST}:{port}: {error}') from None
        self.channels = {
            'joints': json_channel(self.foxglove_context, '/live/joints', 'fes_ros.LiveJoints',
                                   {'type': 'object'}),
            'stimulation': json_channel(self.foxglove_context, '/live/stimulation',
                                        'fes_ros.LiveStimulation', {'type': 'object'}),
            'phase': json_channel(self.foxglove_context, '/live/phase', 'fes_ros.LivePhase',
                                  {'type': 'object'}),
            'hand_forces': json_channel(self.foxglove_context, '/live/hand_forces',
                                        'fes_ros.LiveHandForces', {'type': 'object'}),
            'description': json_channel(self.foxglove_context, '/robot_description',
                                        'std_msgs/msg/String',
                                        {'type': 'object',
                                         'properties': {'data': {'type': 'string'}}}),
            'tf': json_channel(self.foxglove_context, '/tf', 'foxglove.FrameTransforms',
                               FRAME_TRANSFORMS_SCHEMA),
        }
        self.last_phase: Optional[Dict[str, object]] = None
        self.forces: Dict[str, Dict[str, float]] = {}
        self.create_subscription(JointState, 'joint_states', self.on_joint_states, SENSOR_QOS)
        if pose_topic != 'joint_states':
            self.create_subscription(JointState, pose_topic, self.on_pose, SENSOR_QOS)
        self.pose_from_joint_states = pose_topic == 'joint_states'
        self.create_subscription(Phase, 'phase', self.on_phase, LATCHED_QOS)
        self.create_subscription(StimulatorState, 'stim/state', self.on_stimulator, LATCHED_QOS)
        for side in SIDES:
            self.create_subscription(WrenchStamped, f'handles/{side}',
                                     lambda msg, side=side: self.on_handle(side, msg),
                                     SENSOR_QOS)
        self.create_timer(period, self.send_latched)
        self.forwarded = dict.fromkeys(self.channels, 0)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(diagnostics.PERIOD_S, self.publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.send_latched()
        self.get_logger().info(f'Foxglove live view on ws://{HOST}:{self.server.port}')

    def now_ns(self) -> int:
        """Return the node clock in nanoseconds (simulated time in lockstep)."""
        return self.get_clock().now().nanoseconds

    def on_joint_states(self, msg: JointState) -> None:
        """Forward the measured angles; pose the model with them unless told otherwise."""
        self.log('joints', joints_message(msg), stamp_ns(msg.header))
        if self.pose_from_joint_states:
            self.on_pose(msg)

    def on_pose(self, msg: JointState) -> None:
        """Send the joint transforms of the model at these angles (none while one is invalid)."""
        angles = dict(zip(msg.name, msg.position))
        if not all(math.isfinite(angle) for angle in angles.values()):
            return
        transforms = patient_scene.joint_transforms(self.joints, angles)
        message = transforms_message(transforms, self.root, stamp_ns(msg.header))
        self.log('tf', message, stamp_ns(msg.header))

    def on_phase(self, msg: Phase) -> None:
        """Forward the phase and keep it for viewers that connect later."""
        self.last_phase = phase_message(msg, self.now_ns())
        self.log('phase', self.last_phase, self.now_ns())

    def on_stimulator(self, msg: StimulatorState) -> None:
        """Forward what the stimulator delivers."""
        self.log('stimulation', stimulation_message(msg, self.muscles), stamp_ns(msg.header))

    def on_handle(self, side: str, msg: WrenchStamped) -> None:
        """Forward both handles' forces, each message with the latest of the other side."""
        force = msg.wrench.force
        self.forces[side] = {'x': force.x, 'y': force.y, 'z': force.z}
        self.log('hand_forces', {'timestamp': stamp(stamp_ns(msg.header)), **self.forces},
                 stamp_ns(msg.header))

    def log(self, channel: str, message: Dict[str, object], log_time: int) -> None:
        """Send ``message`` to the viewers on ``channel``; count it."""
        self.channels[channel].log(encode(message), log_time=log_time)
        self.forwarded[channel] += 1

    def publish_diagnostics(self) -> None:
        """Publish the server's address and what it forwarded on /diagnostics."""
        self._diagnostics.publish(diagnostics.diagnostic_array(
            self.get_clock().now().to_msg(), self.get_name(), diagnostics.OK,
            f'serving ws://{HOST}:{self.server.port}',
            {'port': self.server.port, **{f'{name}_sent': count
                                          for name, count in self.forwarded.items()}}))

    def send_latched(self) -> None:
        """Send the model and the last phase again, for viewers that connected since."""
        now = self.now_ns()
        self.log('description', self.description, now)
        if self.last_phase is not None:
            self.log('phase', {**self.last_phase, 'timestamp': stamp(now)}, now)

    def destroy_node(self) -> None:
        """Stop the server, then the node."""
        self.server.stop()
        super().destroy_node()


def main(args: Optional[List[str]] = None) -> None:
    """Run the live view node."""
    run_node(LiveViewNode, args)
