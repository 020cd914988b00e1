"""
Test support: a scripted plant publishing known trajectories, and a message collector.

Used by the package's graph tests and benchmarks until (and beside) the real plant node.
"""

import math
import threading
from typing import Callable, Dict, List, Optional, Sequence

from fes_common.qos import SENSOR_QOS
from fes_common.spinning import wait_for
from fes_msgs.msg import AcquisitionFrame
from fes_sensors.boards import board
from fes_sensors.goniometer_node import JOINT_NAMES
from fes_sensors.trajectories import quantise
import numpy as np
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

# Best effort (matches sensor-data publishers), deep: a busy probe loses nothing it compares.
DEEP_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)


def joint_trajectory(t_s: float) -> Dict[str, np.ndarray]:
    """Return angles and velocities of six joints moving differently (each sample unique)."""
    angles, velocities = [], []
    for index, _ in enumerate(JOINT_NAMES):
        # Different amplitudes and phases per joint, inside every joint's plausible range.
        amplitude = 0.15 + 0.05 * index
        period = 1.2 + 0.3 * index
        omega = 2.0 * math.pi / period
        angles.append(0.3 + amplitude * math.sin(omega * t_s + index))
        velocities.append(amplitude * omega * math.cos(omega * t_s + index))
    return {'position': np.array(angles), 'velocity': np.array(velocities)}


class ScriptedPlant(Node):
    """
    Publish a board's AcquisitionFrames from a known trajectory, with the ground truth.

    ``counts_of(k, t)`` gives frame k's counts; for the goniometer the default quantises
    ``joint_trajectory`` exactly as docs/contracts.md encodes angles, and the truth goes out
    on plant/truth/joint_states with the frame's stamp. ``paused`` stops publishing,
    ``skip`` drops that many sequence numbers once.
    """

    def __init__(self, board_name: str = 'goniometer',
                 counts_of: Optional[Callable[[int, float], Sequence[int]]] = None,
                 context: Optional[Context] = None) -> None:
        super().__init__(f'scripted_plant_{board_name}', context=context)
        self.spec = board(board_name)
        self.counts_of = counts_of or self._goniometer_counts
        # Reliable (as the plant in lockstep): best-effort and reliable subscribers both match.
        self.raw_pub = self.create_publisher(AcquisitionFrame, f'plant/raw/{board_name}',
                                             QoSProfile(depth=1000,
                                                        reliability=ReliabilityPolicy.RELIABLE))
        self.truth_pub = self.create_publisher(JointState, 'plant/truth/joint_states',
                                               SENSOR_QOS)
        self.lock = threading.Lock()
        self.sequence = 0
        self.paused = False
        self.skip = 0
        self.truth: List[Dict[str, object]] = []
        self._t0: Optional[float] = None
        self.timer = self.create_timer(1.0 / self.spec.rate_hz, self._tick)

    def vanish(self) -> None:
        """
        Stop publishing and destroy the raw publisher, as a plant that exits.

        Call it only once the plant's executor has stopped: destroying a publisher while an
        executor builds its wait set kills that executor's thread (rclpy InvalidHandle on the
        publisher's event handlers).
        """
        with self.lock:
            self.paused = True
            self.destroy_publisher(self.raw_pub)

    def _goniometer_counts(self, k: int, t_s: float) -> Sequence[int]:
        angles = joint_trajectory(t_s)['position']
        return quantise(angles, self.spec.gain, self.spec.offset, self.spec.count_min,
                        self.spec.count_max).tolist()

    def _tick(self) -> None:
        with self.lock:
            if self.paused:
                return
            self.sequence += 1 + self.skip
            self.skip = 0
            self._publish(self.sequence)

    def _publish(self, k: int) -> None:
        # Sample time from the sequence, as a board clocks its samples.
        t_s = k / self.spec.rate_hz
        stamp = self.get_clock().now().to_msg()
        frame = AcquisitionFrame()
        frame.header.stamp = stamp
        frame.board = self.spec.name
        frame.sequence = k
        frame.counts = [int(c) for c in self.counts_of(k, t_s)]
        if self.spec.name == 'goniometer':
            truth = joint_trajectory(t_s)
            msg = JointState()
            msg.header.stamp = stamp
            msg.name = list(JOINT_NAMES)
            msg.position = truth['position'].tolist()
            msg.velocity = truth['velocity'].tolist()
            self.truth.append({'k': k, 'stamp': stamp, **truth})
            self.truth_pub.publish(msg)
        self.raw_pub.publish(frame)


class Collector(Node):
    """Keep every message of some topics, thread-safely."""

    def __init__(self, name: str, context: Optional[Context] = None) -> None:
        super().__init__(name, context=context)
        self.lock = threading.Lock()
        self.messages: Dict[str, List[object]] = {}

    def collect(self, msg_type: type, topic: str, qos: object = None) -> None:
        """
        Start keeping the messages of ``topic``.

        The default QoS is best effort (it matches sensor-data publishers) with a deep queue,
        so that a busy test process loses none of what it compares.
        """
        if qos is None:
            qos = DEEP_QOS
        self.messages[topic] = []

        def store(msg: object) -> None:
            with self.lock:
                self.messages[topic].append(msg)
        self.create_subscription(msg_type, topic, store, qos)

    def of(self, topic: str) -> List[object]:
        """Return a copy of what ``topic`` has received."""
        with self.lock:
            return list(self.messages[topic])

    def last(self, topic: str) -> Optional[object]:
        """Return the newest message of ``topic``, or None."""
        with self.lock:
            return self.messages[topic][-1] if self.messages[topic] else None


def call(node: Node, srv_type: type, name: str, request: object,
         timeout_s: float = 10.0, attempts: int = 3) -> object:
    """
    Call a service from a node spun elsewhere; return the response (raise on timeout).

    One client per node and service is kept: a fresh client's first response can be lost
    while DDS is still matching the response topic, so an unanswered call is sent again
    (the services called here are idempotent).
    """
    clients = node.__dict__.setdefault('_fes_test_clients', {})
    if name not in clients:
        clients[name] = node.create_client(srv_type, name)
    client = clients[name]
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise TimeoutError(f'service {name} did not appear')
    for _ in range(attempts):
        future = client.call_async(request)
        if wait_for(future.done, timeout_s / attempts):
            return future.result()
        client.remove_pending_request(future)
    raise TimeoutError(f'service {name} did not answer')


def set_parameters(node: Node, target: str, values: Dict[str, object],
                   timeout_s: float = 10.0) -> None:
    """Set parameters of the node ``target`` through its parameter service."""
    request = SetParameters.Request()
    request.parameters = [Parameter(name, value=value).to_parameter_msg()
                          for name, value in values.items()]
    response = call(node, SetParameters, f'{target}/set_parameters', request, timeout_s)
    failed = [r.reason for r in response.results if not r.successful]
    if failed:
        raise ValueError(f'could not set {values} on {target}: {failed}')
