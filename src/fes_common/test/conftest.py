"""Fixtures: each rclpy test gets its own domain and loopback-only discovery."""

from fes_common.testing import rclpy_context, ros_domain_id, ros_env  # noqa: F401
