"""
Pytest fixtures for every rclpy test of the stack (a test dependency: only tests import this).

Each test that starts rclpy gets a ROS_DOMAIN_ID of its own, allocated under a file lock so that
concurrent pytest processes on this machine never share one, and LOCALHOST discovery, so no DDS
traffic leaves loopback. Use from a package's ``test/conftest.py``::

    from fes_common.testing import ros_domain_id, rclpy_context, ros_env  # noqa: F401
"""

import importlib.util
import os
import pathlib
from types import ModuleType
from typing import Dict, Iterator

from fes_common.domains import DomainLease, isolated_ros_environment, LOCK_DIR  # noqa: F401
from fes_common.processes import node_executable, NodeProcess, stop_all  # noqa: F401 (re-exported)
from fes_common.ros_env import default_to_udp_loopback, PROFILES_VARIABLES
from fes_common.spinning import SpinningExecutor, wait_for  # noqa: F401 (re-exported)
import pytest
import rclpy
from rclpy.context import Context


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """Lease a domain ID of this test's own and set it, with LOCALHOST discovery, in os.environ."""
    lease = DomainLease()
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
    # Before this process's first participant: Fast DDS reads its profile once.
    transport: Dict[str, str] = dict(os.environ)
    default_to_udp_loopback(transport)
    for name in PROFILES_VARIABLES:
        if name in transport:
            monkeypatch.setenv(name, transport[name])
    try:
        yield lease.domain_id
    finally:
        lease.release()


@pytest.fixture
def ros_env(ros_domain_id: int) -> Dict[str, str]:
    """Environment for child processes (node executables) that joins this test's domain."""
    return isolated_ros_environment(ros_domain_id)


@pytest.fixture
def rclpy_context(ros_domain_id: int) -> Iterator[Context]:
    """Init an rclpy context on this test's domain; shut it down afterwards."""
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def load_test_helper(test_file: str, name: str) -> ModuleType:
    """
    Import the helper module ``name``.py that sits beside ``test_file`` (a test's ``__file__``).

    pytest runs in importlib mode, where test directories are not on sys.path, so helpers that
    several test modules share are loaded by path.
    """
    spec = importlib.util.spec_from_file_location(name, pathlib.Path(test_file).with_name(
        f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
