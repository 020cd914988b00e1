"""Shared pytest fixtures of fes_plant_sim: the ROS isolation fixtures of fes_common."""

from fes_common.testing import rclpy_context, ros_domain_id, ros_env  # noqa: F401
