"""Environment defaults every process of the stack applies before it starts rclpy."""

import os

DISCOVERY_RANGE_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


def default_to_localhost_discovery() -> None:
    """
    Keep DDS discovery on loopback unless the user chose a range explicitly.

    A neuroprosthesis must not accept stimulation commands from anyone on the clinic network, so
    the safe default is LOCALHOST; set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to span machines.
    """
    os.environ.setdefault(DISCOVERY_RANGE_VARIABLE, 'LOCALHOST')
