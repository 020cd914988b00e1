"""The environment defaults: loopback discovery, and on loopback user data over UDP."""

import os
import pathlib

from fes_common import ros_env
from fes_common.domains import isolated_ros_environment
import pytest

PROFILE = ros_env.PROFILES_VARIABLES[0]


def test_loopback_graphs_get_the_udp_profile_and_it_exists() -> None:
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    ros_env.default_to_udp_loopback(env)
    path = pathlib.Path(env[PROFILE])
    assert path.name == 'fastdds_udp_loopback.xml' and path.is_file()
    assert '<address>127.0.0.1</address>' in path.read_text()


@pytest.mark.parametrize('env', [
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},                   # other machines must reach it
    {},                                                            # range not decided yet
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', PROFILE: '/home/user/mine.xml'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTDDS_DEFAULT_PROFILES_FILE': '/x.xml'},
])
def test_a_choice_of_the_user_or_another_network_is_left_alone(env: dict) -> None:
    before = dict(env)
    ros_env.default_to_udp_loopback(env)
    assert env == before


@pytest.mark.parametrize('rmw', ['', 'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp'])
def test_every_fast_dds_rmw_gets_it(rmw: str) -> None:
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'RMW_IMPLEMENTATION': rmw}
    ros_env.default_to_udp_loopback(env)
    assert env[PROFILE].endswith('fastdds_udp_loopback.xml')


def test_every_entry_point_default_sets_both(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION') + \
            ros_env.PROFILES_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    ros_env.default_to_localhost_discovery()
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert os.environ[PROFILE].endswith('fastdds_udp_loopback.xml')


def test_child_processes_of_a_leased_domain_get_it(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ros_env.PROFILES_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')   # the lease isolates anyway
    env = isolated_ros_environment(7)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env[PROFILE].endswith('fastdds_udp_loopback.xml')


def test_the_shared_memory_profile_for_benchmarks_exists() -> None:
    assert pathlib.Path(ros_env.shared_memory_profile()).is_file()
