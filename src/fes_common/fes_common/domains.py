"""
Leases of ROS domain IDs, so that concurrent graphs on one machine never share a domain.

Tests and the session launcher each take a domain of their own; the lease is an flock on a file,
so it is released even when the process dies.
"""

import fcntl
import os
import pathlib
import tempfile
from typing import Dict, Mapping, Union

from fes_common.ros_env import default_to_udp_loopback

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
    default_to_udp_loopback(env)
    return env


# The largest domain ID Fast DDS can use with its default port mapping (ROS 2 domain ID docs).
MAX_DOMAIN_ID = 232
DOMAIN_VARIABLE = 'ROS_DOMAIN_ID'


class UserDomain:
    """The domain the user chose with ROS_DOMAIN_ID: used as it is, nothing to release."""

    def __init__(self, domain_id: int) -> None:
        self.domain_id = domain_id

    def release(self) -> None:
        """Nothing to give back."""


def session_domain(environ: Mapping[str, str]) -> Union[UserDomain, DomainLease]:
    """
    Return the domain of a session: the user's ROS_DOMAIN_ID when set, else a leased one.

    A user who set ROS_DOMAIN_ID watches the graph from that domain (ros2 topic echo, rqt, a
    bridge); only when it is unset does the session take a free domain of its own.
    """
    text = environ.get(DOMAIN_VARIABLE, '').strip()
    if not text:
        return DomainLease()
    try:
        domain = int(text)
    except ValueError:
        raise ValueError(f"{DOMAIN_VARIABLE}='{text}' is not an integer") from None
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise ValueError(f'{DOMAIN_VARIABLE}={domain} is outside [0, {MAX_DOMAIN_ID}]')
    return UserDomain(domain)


def session_environment(domain: Union[UserDomain, DomainLease]) -> Dict[str, str]:
    """
    Return the environment of a session's nodes on ``domain``.

    A leased domain is isolated (loopback-only discovery, no static peers); on the user's own
    domain the user's discovery settings stand, with loopback-only as the default.
    """
    if isinstance(domain, DomainLease):
        return isolated_ros_environment(domain.domain_id)
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env[DOMAIN_VARIABLE] = str(domain.domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    default_to_udp_loopback(env)
    return env
