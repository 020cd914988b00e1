"""Fixtures of the fes_stimulator tests: an own ROS domain and LOCALHOST discovery per test."""

from fes_common.testing import rclpy_context, ros_domain_id, ros_env  # noqa: F401
