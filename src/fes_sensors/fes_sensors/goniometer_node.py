"""
The goniometer node: joint angles and filtered angular velocities on ``joint_states``.

Serves ``~/zero`` (std_srvs/Trigger): paper 002's automatic calibration when the patient stands,
making the current angles the reference of full extension (docs/contracts.md).
"""

import math
from typing import List, Optional

from fes_common import parameters
from fes_common.contract import JOINT_NAMES
from fes_common.node_main import run_node
from fes_common.qos import SENSOR_QOS
from fes_sensors.pipeline import Sample
from fes_sensors.sensor_node import SensorNode
from fes_sensors.velocity_filter import delay_samples, design_lowpass, VelocityEstimator
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

# Plausible angles, rad (a choice, not from the papers: beyond these a goniometer has slipped or
# broken): hip -30..130 deg, knee -20..150 deg (0 = full extension), ankle -60..60 deg.
RANGE_MIN = (-0.52, -0.35, -1.05, -0.52, -0.35, -1.05)
RANGE_MAX = (2.27, 2.62, 1.05, 2.27, 2.62, 1.05)


class GoniometerNode(SensorNode):
    """Electrogoniometers at hip, knee and ankle of both legs (paper 002)."""

    def __init__(self) -> None:
        super().__init__('goniometer', 'goniometer', JOINT_NAMES, RANGE_MIN, RANGE_MAX)

    def declare_outputs(self) -> None:
        """Declare the frame id, velocity filter and zeroing parameters; joint_states, ~/zero."""
        self.frame_id = parameters.declare_string(
            self, 'frame_id', '', 'header.frame_id of joint_states', read_only=True)
        taps = parameters.declare_int(
            self, 'velocity_filter.num_taps', 7, 5, 9,
            'length of the velocity FIR (odd; above 9 taps its pass band ripples above 1)',
            read_only=True)
        cutoff_hz = parameters.declare_float(
            self, 'velocity_filter.cutoff_hz', 27.5, 25.0, 30.0,
            '-3 dB frequency of the velocity FIR, Hz (paper 002: 25-30 Hz at 100 Hz)',
            read_only=True)
        self.max_zero_rad = math.radians(parameters.declare_float(
            self, 'zero.max_correction_deg', 20.0, 0.0, 90.0,
            '~/zero refuses if any angle is further than this from its reference, deg',
            read_only=True))
        try:
            self.taps = design_lowpass(taps, cutoff_hz, self.spec.rate_hz)
        except ValueError as error:
            raise parameters.ParameterError('velocity_filter.num_taps', str(error)) from None
        self.estimators = [VelocityEstimator(self.taps, self.spec.rate_hz)
                           for _ in self.channel_names]
        self.joint_pub = self.create_publisher(JointState, 'joint_states', SENSOR_QOS)
        self.create_service(Trigger, '~/zero', self._on_zero)
        self.get_logger().info(
            f'velocity FIR: {taps} taps, -3 dB at {cutoff_hz} Hz, delay '
            f'{delay_samples(taps) / self.spec.rate_hz * 1e3:.1f} ms')

    def publish_sample(self, sample: Sample, stamp: Time) -> None:
        """Publish the angles and their filtered velocities."""
        # Velocities from the uncorrected angles: zeroing shifts them by a constant, which must
        # not show up as a step in the difference.
        velocities: List[float] = [
            estimator.update(float(angle), sample.periods)
            for estimator, angle in zip(self.estimators, sample.uncorrected)]
        msg = JointState()
        msg.header.stamp = stamp.to_msg()
        msg.header.frame_id = self.frame_id
        msg.name = list(self.channel_names)
        msg.position = [float(v) for v in sample.values]
        msg.velocity = velocities
        self.joint_pub.publish(msg)

    def _on_zero(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        with self._lock:
            try:
                reference = self.pipeline.zero(self.max_zero_rad, self.now_s())
            except ValueError as error:
                response.success = False
                response.message = f'not zeroed: {error}'
            else:
                response.success = True
                response.message = 'zeroed: ' + ', '.join(
                    f'{name}={math.degrees(value):.2f} deg'
                    for name, value in zip(self.channel_names, reference))
        # Two call sites: rclpy refuses one call site logging at two severities.
        if response.success:
            self.get_logger().info(response.message)
        else:
            self.get_logger().warning(response.message)
        return response


def main(args: Optional[List[str]] = None) -> None:
    """Run the goniometer node."""
    run_node(GoniometerNode, args)
