"""The test fixtures isolate graphs: distinct domains, loopback-only discovery."""

import os
import subprocess
import sys

from fes_common.testing import DomainLease, isolated_ros_environment, LOCK_DIR
from rclpy.context import Context


def test_leases_are_distinct_within_a_process() -> None:
    leases = [DomainLease() for _ in range(5)]
    try:
        assert len({lease.domain_id for lease in leases}) == 5
    finally:
        for lease in leases:
            lease.release()


def test_successive_leases_of_a_process_do_not_reuse_a_released_domain() -> None:
    used = []
    for _ in range(20):
        lease = DomainLease()
        used.append(lease.domain_id)
        lease.release()
    assert len(set(used)) == 20, used


def test_a_leased_domain_is_refused_to_another_process() -> None:
    lease = DomainLease()
    try:
        probe = ('import fcntl, sys\n'
                 f"handle = open({str(LOCK_DIR / f'{lease.domain_id}.lock')!r}, 'w')\n"
                 'try:\n'
                 '    fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)\n'
                 'except BlockingIOError:\n'
                 '    sys.exit(3)\n')
        assert subprocess.run([sys.executable, '-c', probe]).returncode == 3
    finally:
        lease.release()
    released = subprocess.run([sys.executable, '-c', probe])
    assert released.returncode == 0, 'a released domain must be free again'


def test_child_environment_is_loopback_only() -> None:
    env = isolated_ros_environment(42)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert 'ROS_STATIC_PEERS' not in env


def test_rclpy_context_uses_the_leased_domain(rclpy_context: Context,
                                              ros_domain_id: int) -> None:
    assert rclpy_context.ok()
    assert rclpy_context.get_domain_id() == ros_domain_id
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
