"""
Suite-wide collection rule: every test that starts ROS is marked ``graph``.

A test starts ROS through the fixtures of fes_common.testing (its own ROS domain) or, for the
few that lease a domain themselves (the soak, the loop benchmark), carries the marker in its
module. ``./fes test`` runs the other tests on both cores and the graphs one at a time: a graph
starts up to a dozen node processes with real-time deadlines and needs the machine to itself.
"""

from typing import List

import pytest

ROS_FIXTURES = frozenset({'ros_domain_id', 'ros_env', 'rclpy_context'})


def pytest_collection_modifyitems(config: pytest.Config, items: List[pytest.Item]) -> None:
    """Mark each test that uses a ROS fixture (directly or through another fixture) ``graph``."""
    for item in items:
        if ROS_FIXTURES & set(getattr(item, 'fixturenames', ())):
            item.add_marker(pytest.mark.graph)
