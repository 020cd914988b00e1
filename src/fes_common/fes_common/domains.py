"""
Leases of ROS domain IDs, so that concurrent graphs on one machine never share a domain.

Tests and the session launcher each take a domain of their own; the lease is an flock on a file,
so it is released even when the process dies.
"""

import fcntl
import os
import pathlib
import tempfile
from typing import Dict

# Domain IDs 0 and 1 are left to users; Fast DDS allows up to 232 with default ports.
FIRST_DOMAIN = 2
LAST_DOMAIN = 200
LOCK_DIR = pathlib.Path(tempfile.gettempdir()) / 'fes_ros_domains'
# Successive leases of one process (a test session) start after the last one, so each graph gets
# a domain no earlier graph of the process used: a process killed with SIGKILL leaves Fast DDS
# shared-memory ports behind (named by domain and participant index), and a later participant
# opening a stale port can lose or stall its traffic (eProsima/Fast-DDS issues 5053, 5469).
_leases_taken = 0


class DomainLease:
    """An exclusive claim on one ROS domain ID, held through an flock'ed file."""

    def __init__(self) -> None:
        global _leases_taken
        LOCK_DIR.mkdir(exist_ok=True)
        span = LAST_DOMAIN - FIRST_DOMAIN + 1
        start = FIRST_DOMAIN + (os.getpid() + _leases_taken) % span
        for offset in range(span):
            domain = FIRST_DOMAIN + (start - FIRST_DOMAIN + offset) % span
            handle = open(LOCK_DIR / f'{domain}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            self.domain_id = domain
            self._handle = handle
            _leases_taken += offset + 1
            return
        raise RuntimeError('no free ROS domain ID left to lease')

    def release(self) -> None:
        """Give the domain back."""
        fcntl.flock(self._handle, fcntl.LOCK_UN)
        self._handle.close()


def isolated_ros_environment(domain_id: int) -> Dict[str, str]:
    """Return os.environ with loopback-only discovery and the given domain, for child processes."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONUNBUFFERED'] = '1'
    return env
