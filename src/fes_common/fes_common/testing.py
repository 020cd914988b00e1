"""
Pytest fixtures and helpers for every rclpy test of the stack.

Each test that starts rclpy gets a ROS_DOMAIN_ID of its own, allocated under a file lock so that
concurrent pytest processes on this machine never share one, and LOCALHOST discovery, so no DDS
traffic leaves loopback. Use from a package's ``test/conftest.py``::

    from fes_common.testing import ros_domain_id, rclpy_context, ros_env  # noqa: F401
"""

import importlib.util
import pathlib
import threading
import time
from types import ModuleType
from typing import Callable, Dict, Iterator, List

from fes_common.domains import DomainLease, isolated_ros_environment, LOCK_DIR  # noqa: F401
from fes_common.processes import node_executable, NodeProcess, stop_all  # noqa: F401 (re-exported)
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


@pytest.fixture
def ros_domain_id(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """Lease a domain ID of this test's own and set it, with LOCALHOST discovery, in os.environ."""
    lease = DomainLease()
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(lease.domain_id))
    monkeypatch.delenv('ROS_STATIC_PEERS', raising=False)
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


class SpinningExecutor:
    """
    A single-threaded executor spinning the given nodes in a background thread.

    Single-threaded: rclpy's MultiThreadedExecutor spends most of a core re-polling entities
    whose callbacks are in flight, which starved the nodes under test on a 2-core machine
    (a lockstep graph ran 4 times slower than real time). Tests call services and wait on
    futures from their own thread, so one spinning thread is enough.
    """

    def __init__(self, context: Context, nodes: List[Node]) -> None:
        self.executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)

    def __enter__(self) -> 'SpinningExecutor':
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop spinning and wait for the thread (idempotent): the nodes are then safe to edit."""
        self.executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=5.0)


def wait_for(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.01) -> bool:
    """Poll ``predicate`` until it is true or ``timeout_s`` passes; return its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())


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
