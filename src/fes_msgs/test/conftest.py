"""Fixtures: each rclpy test gets its own domain and loopback-only discovery."""

import pathlib
import sys

from fes_common.testing import rclpy_context, ros_domain_id, ros_env  # noqa: F401

sys.path.insert(0, str(pathlib.Path(__file__).parent))
