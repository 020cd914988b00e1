"""Fixtures of the fes_sensors tests: ROS isolation (fes_common.testing)."""

from typing import Iterator, List

from fes_common.testing import rclpy_context, ros_domain_id, ros_env  # noqa: F401
import pytest
from rclpy.context import Context
from rclpy.node import Node


@pytest.fixture
def test_nodes(rclpy_context: Context) -> Iterator[List[Node]]:  # noqa: F811
    """
    Collect the test's own nodes and destroy them before the context goes.

    A node left alive keeps its DDS participant, and with it its publishers, visible to the
    next test that leases the same domain (a scripted plant would look connected).
    """
    created: List[Node] = []
    yield created
    for node in created:
        node.destroy_node()
