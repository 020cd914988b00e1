"""The handle node: reaction forces of the support handles on ``handles/<side>``."""

import math
from typing import List, Optional

from fes_common import parameters
from fes_common.node_main import run_node
from fes_common.qos import SENSOR_QOS
from fes_sensors.pipeline import Sample
from fes_sensors.sensor_node import SensorNode
from geometry_msgs.msg import WrenchStamped
from rclpy.time import Time

SIDES = ('left', 'right')
CHANNEL_NAMES = ('left_fx', 'left_fy', 'left_fz', 'right_fx', 'right_fy', 'right_fz')
# Full scale +-1000 N in 12 bits (docs/contracts.md); a saturated channel (0 or 4095 counts) is
# out of range since the true force is unknown: one count (0.49 N) inside full scale.
RANGE_MIN = (-999.5,) * 6
RANGE_MAX = (999.5,) * 6


class HandleNode(SensorNode):
    """Three-axis force sensors in the left and right support handles (paper 002, Fig. 6)."""

    def __init__(self) -> None:
        super().__init__('handle', 'handle', CHANNEL_NAMES, RANGE_MIN, RANGE_MAX)

    def declare_outputs(self) -> None:
        """Declare the frame ids; one WrenchStamped publisher per side."""
        self.frame_ids = parameters.declare_string_list(
            self, 'frame_ids', ['handle_left', 'handle_right'],
            'header.frame_id of the left and right handle', length=2, read_only=True)
        self.wrench_pubs = [self.create_publisher(WrenchStamped, f'handles/{side}', SENSOR_QOS)
                            for side in SIDES]

    def publish_sample(self, sample: Sample, stamp: Time) -> None:
        """Publish both handles' forces; torques are not measured (NaN)."""
        stamp_msg = stamp.to_msg()
        for index, publisher in enumerate(self.wrench_pubs):
            msg = WrenchStamped()
            msg.header.stamp = stamp_msg
            msg.header.frame_id = self.frame_ids[index]
            fx, fy, fz = (float(v) for v in sample.values[3 * index:3 * index + 3])
            msg.wrench.force.x = fx
            msg.wrench.force.y = fy
            msg.wrench.force.z = fz
            msg.wrench.torque.x = math.nan
            msg.wrench.torque.y = math.nan
            msg.wrench.torque.z = math.nan
            publisher.publish(msg)


def main(args: Optional[List[str]] = None) -> None:
    """Run the handle-force node."""
    run_node(HandleNode, args)
