"""Fixtures of the fes_sensors tests: ROS isolation (fes_common.testing)."""

from fes_common.testing import rclpy_context, ros_domain_id, ros_env  # noqa: F401
