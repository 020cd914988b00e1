"""
A stray publisher of stim/command for the authority graph test, run as its own process.

Not a test module: ``python foreign_publisher.py NODE SOURCE FIRST_SEQUENCE SECONDS`` publishes
a high command (every channel at 450 us, 120 mA, phase STANDING) at 100 Hz with sequences from
FIRST_SEQUENCE, prints 'publishing' when the stimulator has matched it, then leaves cleanly.
"""

import sys
import time


def main() -> None:
    """Publish as told, then leave the graph."""
    import rclpy
    from fes_common.qos import COMMAND_QOS
    from fes_msgs.msg import Phase, StimulationCommand
    node_name, source, first, seconds = sys.argv[1], sys.argv[2], int(sys.argv[3]), \
        float(sys.argv[4])
    rclpy.init()
    node = rclpy.create_node(node_name)
    publisher = node.create_publisher(StimulationCommand, 'stim/command', COMMAND_QOS)
    end = time.monotonic() + 10.0
    while publisher.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    print('publishing', flush=True)
    sequence = first
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        msg = StimulationCommand(source=source, phase=Phase.STANDING, sequence=sequence % 2 ** 32)
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.pulse_width_us = [450.0] * 8
        msg.current_ma = [120.0] * 8
        publisher.publish(msg)
        sequence += 1
        time.sleep(0.01)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
