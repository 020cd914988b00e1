"""Fixtures shared by the fes_bringup tests: each rclpy test on a ROS domain of its own."""

from fes_common.testing import rclpy_context, ros_domain_id, ros_env  # noqa: F401
