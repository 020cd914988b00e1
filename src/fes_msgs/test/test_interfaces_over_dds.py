"""Every fes_msgs type published in one process arrives in another, field for field (Fast DDS)."""

import pathlib
import subprocess
import sys
from typing import Any, Dict

from fes_common.qos import LATCHED_QOS
from fes_common.testing import SpinningExecutor, wait_for
from rclpy.context import Context
from rclpy.node import Node
from sample_messages import message_types, sample

CHILD = pathlib.Path(__file__).with_name('dds_publisher_child.py')
SEED = 7


def test_every_message_type_crosses_processes(rclpy_context: Context,
                                              ros_env: Dict[str, str]) -> None:
    assert ros_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    received: Dict[str, Any] = {}
    node = Node('fes_msgs_test_subscriber', context=rclpy_context)
    for name, message_type in message_types().items():
        node.create_subscription(message_type, f'fes_test/{name}',
                                 lambda msg, name=name: received.setdefault(name, msg),
                                 LATCHED_QOS)
    child_env = dict(ros_env)
    child_env['PYTHONPATH'] = f"{CHILD.parent}:{ros_env.get('PYTHONPATH', '')}"
    child = subprocess.Popen([sys.executable, str(CHILD), str(SEED)], env=child_env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        with SpinningExecutor(rclpy_context, [node]):
            arrived = wait_for(lambda: len(received) == len(message_types()), timeout_s=30.0)
        assert child.poll() is None, child.stdout.read()
        assert arrived, f'missing: {sorted(set(message_types()) - set(received))}'
    finally:
        child.terminate()
        child.wait(timeout=10)
        node.destroy_node()
    for name in message_types():
        expected = sample(name, SEED)
        assert received[name] == expected, name
        assert received[name] != message_types()[name](), name
