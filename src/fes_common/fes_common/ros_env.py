"""Environment defaults every process of the stack applies before it starts rclpy."""

import os
from typing import MutableMapping

from fes_common.config import config_path

DISCOVERY_RANGE_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
# The variables Fast DDS reads its XML profiles file from (2.x name, then the 3.x one).
PROFILES_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
PROFILES_NAMESPACE = 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'   # their XML
FAST_DDS_RMW = 'rmw_fastrtps_cpp'   # Jazzy's default RMW_IMPLEMENTATION (also when empty)
FAST_DDS_RMW_PREFIX = 'rmw_fastrtps'  # rmw_fastrtps_cpp and rmw_fastrtps_dynamic_cpp


def udp_loopback_profile() -> str:
    """Return the installed Fast DDS profile that has user data sent over UDP on 127.0.0.1."""
    return str(config_path('fes_common', 'dds', 'fastdds_udp_loopback.xml'))


def shared_memory_profile() -> str:
    """Return the installed Fast DDS profile that keeps Fast DDS's shared-memory default."""
    return str(config_path('fes_common', 'dds', 'fastdds_shared_memory.xml'))


def default_to_udp_loopback(env: MutableMapping[str, str]) -> None:
    """
    On a loopback-only Fast DDS graph, send user data over UDP 127.0.0.1, not shared memory.

    A writer whose shared-memory reader was SIGKILLed blocks in publish() for 1-2 s, and a
    participant started after a SIGKILLed one can open its stale port and never hear some
    writers (eProsima/Fast-DDS issues 5053, 5469, 6535): a restarted controller then got no
    phase. Over UDP neither happens (``./fes bench dds_stall``, the soak). Every process of the
    graph must use it (one without it announces shared memory again), so every entry point sets
    it here. A profile the user chose stands; a SUBNET graph is left alone (this profile would
    keep it from receiving from other machines).
    """
    if env.get(DISCOVERY_RANGE_VARIABLE) != 'LOCALHOST':
        return
    if not (env.get('RMW_IMPLEMENTATION') or FAST_DDS_RMW).startswith(FAST_DDS_RMW_PREFIX):
        return
    if any(env.get(name) for name in PROFILES_VARIABLES):
        return
    env[PROFILES_VARIABLES[0]] = udp_loopback_profile()


def default_to_localhost_discovery() -> None:
    """
    Keep DDS discovery on loopback unless the user chose a range explicitly.

    A neuroprosthesis must not accept stimulation commands from anyone on the clinic network, so
    the safe default is LOCALHOST; set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to span machines.
    On loopback the user data then goes over UDP (``default_to_udp_loopback``).
    """
    os.environ.setdefault(DISCOVERY_RANGE_VARIABLE, 'LOCALHOST')
    default_to_udp_loopback(os.environ)
