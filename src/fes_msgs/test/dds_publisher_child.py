"""
Child process of test_interfaces_over_dds: publishes one sample of every fes_msgs type.

Each sample goes out latched on ``fes_test/<TypeName>`` and the process spins until it is
interrupted, so the parent (another process) can join late and still receive every message.
"""

import sys

from fes_common.qos import LATCHED_QOS
import rclpy
from rclpy.executors import ExternalShutdownException
from sample_messages import message_types, sample


def main() -> None:
    seed = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('fes_msgs_test_publisher')
    publishers = []
    try:
        for name, message_type in message_types().items():
            publisher = node.create_publisher(message_type, f'fes_test/{name}', LATCHED_QOS)
            publisher.publish(sample(name, seed))
            publishers.append(publisher)
        print('published', flush=True)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
