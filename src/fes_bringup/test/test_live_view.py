"""
The live view, checked from a Foxglove client and against Pinocchio.

A WebSocket client connects to the node, subscribes, and checks what it receives against what
was published on the ROS side; the model's transforms are compared with Pinocchio's.
"""

import json
import math
import pathlib
import socket
import struct
import time
from typing import Dict, List
import xml.etree.ElementTree as ElementTree

from diagnostic_msgs.msg import DiagnosticArray
from fes_bringup import live_view, patient_scene
from fes_common.qos import LATCHED_QOS, SENSOR_QOS
from fes_common.testing import NodeProcess, SpinningExecutor, wait_for
from fes_msgs.msg import Phase, StimulatorState
from fes_plant_sim.patient import load_named
from fes_plant_sim.plant import Plant
from geometry_msgs.msg import WrenchStamped
import numpy as np
import pinocchio as pin
import pytest
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState
from websockets.sync.client import connect

PROFILE = 'p1_paper002_female'
# The WebSocket subprotocol of the Foxglove SDK's server (what the Foxglove app asks for).
SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01   # binary opcode of a message on a subscribed channel
KNEE_RAD = 0.5
TOPICS = ('/live/joints', '/live/stimulation', '/live/phase', '/live/hand_forces',
          '/robot_description', '/tf')


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def listening_addresses(port: int) -> List[str]:
    """Return the local addresses (hex, as /proc/net/tcp{,6} has them) listening on ``port``."""
    found = []
    for table in ('/proc/net/tcp', '/proc/net/tcp6'):
        for line in pathlib.Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(':')
            if state == '0A' and int(hex_port, 16) == port:
                found.append(address)
    return found


def scene_poses(plant: Plant, q: np.ndarray) -> Dict[str, patient_scene.Transform]:
    """Return the live view's pose of every link with the plant at configuration ``q``."""
    plant.q = np.array(q, float)
    joints = patient_scene.parse_joints(plant.urdf)
    return patient_scene.world_poses(patient_scene.root_link(plant.urdf),
                                     patient_scene.joint_transforms(joints, plant.body_pose()))


def test_the_model_transforms_are_pinocchio_s() -> None:
    plant = Plant(load_named(PROFILE))
    # Away from the seated posture in every coordinate, prismatic ones included.
    q = plant.seated_posture() + np.random.default_rng(3).uniform(-0.3, 0.3, plant.model.nq)
    poses = scene_poses(plant, q)
    pin.forwardKinematics(plant.model, plant.data, q)
    for joint in patient_scene.parse_joints(plant.urdf):
        placement = plant.data.oMi[plant.model.getJointId(joint.name)]
        pose = poses[joint.child]
        np.testing.assert_allclose(pose.translation, placement.translation, atol=1e-12)
        x, y, z, w = pose.rotation
        np.testing.assert_allclose(pin.Quaternion(w, x, y, z).matrix(), placement.rotation,
                                   atol=1e-12)


def test_seated_the_hip_is_behind_the_knee_and_the_head_above_it() -> None:
    plant = Plant(load_named(PROFILE))
    poses = scene_poses(plant, plant.seated_posture())
    by_joint = {joint.name: poses[joint.child].translation
                for joint in patient_scene.parse_joints(plant.urdf)}
    for side in ('left', 'right'):
        knee, hip, ankle = (by_joint[f'{name}_{side}'] for name in ('knee', 'hip', 'ankle'))
        # Knee flexed 90 deg with the shank vertical: the thigh is about level, the hip behind
        # the knee (x forward) at the seat's height, the ankle under the knee near the floor.
        assert hip[0] < knee[0] - 0.3 and abs(hip[2] - knee[2]) < 0.1
        assert abs(ankle[0] - knee[0]) < 0.05 and 0.0 < ankle[2] < 0.15
    assert by_joint['neck'][2] > by_joint['hip_left'][2] + 0.4


def test_the_urdf_gets_a_shape_in_every_link() -> None:
    urdf = live_view.patient_scene.with_visuals(Plant(load_named(PROFILE)).urdf)
    links = urdf.count('<link ')
    assert links > 5 and urdf.count('<visual>') >= links
    assert urdf.count('<cylinder ') >= 6 and urdf.count('<sphere ') >= 1
    root = ElementTree.fromstring(urdf)
    assert all(link.find('visual') is not None for link in root.iter('link'))


class RosSide:
    """Publishes one of each message the live view forwards."""

    def __init__(self, context: Context) -> None:
        self.node = Node('live_view_test', context=context)
        self.joints = self.node.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.phase = self.node.create_publisher(Phase, 'phase', LATCHED_QOS)
        self.stim = self.node.create_publisher(StimulatorState, 'stim/state', LATCHED_QOS)
        self.handles = {side: self.node.create_publisher(WrenchStamped, f'handles/{side}',
                                                         SENSOR_QOS)
                        for side in ('left', 'right')}
        self.phase.publish(Phase(phase=Phase.STANDING, previous_phase=Phase.STANDING_UP,
                                 reason='upright'))
        self.status: Dict[str, str] = {}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 10)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == 'live_view':
                self.status = {'message': status.message,
                               **{pair.key: pair.value for pair in status.values}}

    def publish(self, sequence: int) -> None:
        stamp = self.node.get_clock().now().to_msg()
        joints = JointState(name=['hip_left', 'knee_left', 'knee_right'],
                            position=[0.1, KNEE_RAD, 0.4], velocity=[0.0, -1.0, 0.0])
        joints.header.stamp = stamp
        self.joints.publish(joints)
        state = StimulatorState(pulse_width_us=[320.0, 0, 250.0, 0, 300.0, 0, 0, 0],
                                current_ma=[110.0] * 8, last_command_sequence=sequence)
        state.header.stamp = stamp
        self.stim.publish(state)
        for side, force in (('left', 160.0), ('right', 150.0)):
            wrench = WrenchStamped()
            wrench.header.stamp = stamp
            wrench.wrench.force.y = force
            self.handles[side].publish(wrench)


def test_a_foxglove_client_receives_the_session(ros_env: Dict[str, str],
                                                rclpy_context: Context,
                                                tmp_path: pathlib.Path) -> None:
    port = free_port()
    ros = RosSide(rclpy_context)
    received: Dict[str, List[dict]] = {topic: [] for topic in TOPICS}
    with NodeProcess('fes_bringup', 'live_view', ros_env,
                     ros_args=['-p', f'port:={port}', '-p', f'profile:={PROFILE}',
                               '-p', 'latched_period_s:=0.2'],
                     log_path=str(tmp_path / 'live_view.log')) as process:
        deadline = time.monotonic() + 30.0
        while not listening_addresses(port):
            assert process.process.poll() is None, (tmp_path / 'live_view.log').read_text()
            assert time.monotonic() < deadline, 'the live view never listened'
            time.sleep(0.1)
        assert set(listening_addresses(port)) == {'0100007F'}   # 127.0.0.1 only
        with connect(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                     open_timeout=10) as client:
            assert client.subprotocol == SUBPROTOCOL
            channels: Dict[int, dict] = {}
            subscribed: Dict[int, str] = {}
            sequence = 0
            next_publish = time.monotonic()
            while (time.monotonic() < deadline and
                   not all(len(messages) >= 2 for messages in received.values())):
                if time.monotonic() >= next_publish:   # 10 Hz: the client keeps up
                    ros.publish(sequence)
                    sequence += 1
                    next_publish += 0.1
                try:
                    frame = client.recv(timeout=0.01)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    control = json.loads(frame)
                    if control['op'] == 'advertise':
                        for channel in control['channels']:
                            channels[channel['id']] = channel
                            subscribed[len(subscribed) + 1] = channel['topic']
                            client.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                                {'id': len(subscribed), 'channelId': channel['id']}]}))
                    continue
                assert frame[0] == MESSAGE_DATA
                subscription, _ = struct.unpack_from('<IQ', frame, 1)
                received[subscribed[subscription]].append(json.loads(frame[13:]))
        # Its own status on /diagnostics: the address, and what it sent.
        with SpinningExecutor(rclpy_context, [ros.node]):
            assert wait_for(lambda: int(ros.status.get('joints_sent', 0)) >= 2, 10.0)
        assert ros.status['message'] == f'serving ws://127.0.0.1:{port}'
        assert int(ros.status['stimulation_sent']) >= 2 and int(ros.status['tf_sent']) >= 2
    assert {channel['topic'] for channel in channels.values()} == set(TOPICS)
    assert {channel['encoding'] for channel in channels.values()} == {'json'}
    missing = [topic for topic, messages in received.items() if not messages]
    assert not missing, f'nothing received on {missing}'

    joints = received['/live/joints'][-1]
    assert joints['knee_left_deg'] == pytest.approx(math.degrees(KNEE_RAD))
    assert joints['knee_left_velocity_deg_s'] == pytest.approx(math.degrees(-1.0))
    assert joints['hip_left_deg'] == pytest.approx(math.degrees(0.1))
    stimulation = received['/live/stimulation'][-1]
    assert stimulation['pulse_width_us'] == [320.0, 0, 250.0, 0, 300.0, 0, 0, 0]
    assert stimulation['quadriceps_left_us'] == 320.0
    assert stimulation['gluteal_left_us'] == 250.0
    assert stimulation['quadriceps_right_us'] == 300.0
    phase = received['/live/phase'][-1]
    assert (phase['name'], phase['previous'], phase['reason']) == (
        'STANDING', 'STANDING_UP', 'upright')
    forces = received['/live/hand_forces'][-1]
    assert forces['left']['y'] == 160.0 and forces['right']['y'] == 150.0
    assert '<robot' in received['/robot_description'][0]['data']
    assert '<visual>' in received['/robot_description'][0]['data']
    transforms = {t['child_frame_id']: t for t in received['/tf'][-1]['transforms']}
    assert transforms['pelvis_x_link']['parent_frame_id'] == patient_scene.WORLD_FRAME
    assert all(t['child_frame_id'] != t['parent_frame_id'] for t in transforms.values())
    # The left knee joint turns the left shank by the published angle (its origin has no
    # rotation); the right one by the right knee's.
    for frame, angle in (('shank_left', KNEE_RAD), ('shank_right', 0.4)):
        turn = transforms[frame]['rotation']
        sine = math.sqrt(turn['x'] ** 2 + turn['y'] ** 2 + turn['z'] ** 2)
        assert 2.0 * math.atan2(sine, turn['w']) == pytest.approx(angle)


def test_a_nan_reading_is_sent_as_null_and_keeps_the_valid_values() -> None:
    msg = JointState(name=['knee_left', 'knee_right'], position=[float('nan'), KNEE_RAD],
                     velocity=[float('inf'), 0.0])
    decoded = json.loads(live_view.encode(live_view.joints_message(msg)))
    assert decoded['knee_left_deg'] is None and decoded['knee_left_velocity_deg_s'] is None
    assert decoded['knee_right_deg'] == pytest.approx(math.degrees(KNEE_RAD))


def layout_paths(node: object) -> List[str]:
    """Return every message path (``value``, ``xValuePath``, ``topic``) in a layout's JSON."""
    found: List[str] = []
    if isinstance(node, dict):
        for key, value in node.items():
            if key in ('value', 'xValuePath', 'topic') and isinstance(value, str):
                found.append(value)
            else:
                found += layout_paths(value)
    elif isinstance(node, list):
        for item in node:
            found += layout_paths(item)
    return found


def test_the_layout_in_the_repository_shows_what_the_live_view_sends() -> None:
    from fes_bringup import foxglove_layout
    from fes_common.contract import JOINT_NAMES
    committed = pathlib.Path(__file__).resolve().parents[3] / 'docs' / 'foxglove' / \
        'session_layout.json'
    assert committed.read_text() == foxglove_layout.layout_json(), \
        'regenerate: python -m fes_bringup.foxglove_layout docs/foxglove/session_layout.json'
    # One message of each channel, as the live view builds it.
    samples = {
        '/live/joints': live_view.joints_message(JointState(
            name=list(JOINT_NAMES), position=[0.1] * 6, velocity=[0.2] * 6)),
        '/live/stimulation': live_view.stimulation_message(
            StimulatorState(), list(live_view.DEFAULT_CHANNEL_MUSCLES)),
        '/live/phase': live_view.phase_message(Phase(), 0),
        '/live/hand_forces': {side: {'x': 0.0, 'y': 0.0, 'z': 0.0} for side in ('left', 'right')},
    }
    paths = layout_paths(json.loads(committed.read_text()))
    assert len(paths) > 20
    for path in paths:
        if path == foxglove_layout.DESCRIPTION_TOPIC:
            continue
        topic, *fields = path.split('.')
        value = samples[topic]
        for field in fields:
            assert field in value, f'{path}: the live view sends no {field}'
            value = value[field]
        assert isinstance(value, (int, float, str)), path
