"""The gyroscope node: segment angular velocities on ``imu/<segment>`` (sensor_msgs/Imu)."""

from typing import List, Optional

from fes_common import parameters
from fes_common.contract import GYRO_SEGMENTS
from fes_common.node_main import run_node
from fes_common.parameters import ParameterError
from fes_common.qos import SENSOR_QOS
from fes_sensors.pipeline import Sample
from fes_sensors.sensor_node import SensorNode
from rclpy.time import Time
from sensor_msgs.msg import Imu

SEGMENTS = GYRO_SEGMENTS   # channel order of docs/contracts.md
AXES = ('x', 'y', 'z')
# Full scale is +-2000 deg/s = +-34.91 rad/s; a saturated axis is out of range (a choice).
FULL_SCALE_RAD_S = 34.9


class GyroNode(SensorNode):
    """Gyroscopes on seven segments, three axes each (21 channels, 200 Hz)."""

    def __init__(self) -> None:
        names = [f'{segment}_{axis}' for segment in SEGMENTS for axis in AXES]
        count = len(names)
        super().__init__('gyro', 'gyro', names, (-FULL_SCALE_RAD_S,) * count,
                         (FULL_SCALE_RAD_S,) * count)

    def declare_outputs(self) -> None:
        """Declare the segments and their frame ids; one Imu publisher per segment."""
        self.segments = parameters.declare_string_list(
            self, 'segments', SEGMENTS, 'segment of every gyroscope, in board order (imu/<name>)',
            length=len(SEGMENTS), read_only=True)
        self.frame_ids = parameters.declare_string_list(
            self, 'frame_ids', SEGMENTS, 'header.frame_id of every segment', length=len(SEGMENTS),
            read_only=True)
        if len(set(self.segments)) != len(self.segments):
            raise ParameterError('segments', f'names repeat: {self.segments}')
        self.imu_pubs = [self.create_publisher(Imu, f'imu/{segment}', SENSOR_QOS)
                         for segment in self.segments]

    def publish_sample(self, sample: Sample, stamp: Time) -> None:
        """Publish the angular velocity of every segment (no orientation, no acceleration)."""
        stamp_msg = stamp.to_msg()
        for index, publisher in enumerate(self.imu_pubs):
            x, y, z = (float(v) for v in sample.values[3 * index:3 * index + 3])
            msg = Imu()
            msg.header.stamp = stamp_msg
            msg.header.frame_id = self.frame_ids[index]
            msg.orientation_covariance[0] = -1.0          # sensor_msgs/Imu: not measured
            msg.linear_acceleration_covariance[0] = -1.0  # likewise
            msg.angular_velocity.x = x
            msg.angular_velocity.y = y
            msg.angular_velocity.z = z
            publisher.publish(msg)


def main(args: Optional[List[str]] = None) -> None:
    """Run the gyroscope node."""
    run_node(GyroNode, args)
