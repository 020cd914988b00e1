"""
Every dependency in a package.xml is a workspace package or a rosdep key known to exist.

``rosdep install --from-paths src`` fails on a key rosdep does not have (``python3-mcap`` is
not one). The keys below were looked up in ros/rosdistro (jazzy/distribution.yaml for ROS
packages, rosdep/python.yaml for Python ones); a new dependency must be looked up and added.
"""

import pathlib
import xml.etree.ElementTree as ElementTree

SRC = pathlib.Path(__file__).resolve().parents[2]
ROS_PACKAGES = {
    'ament_cmake', 'ament_cmake_pytest', 'ament_flake8', 'ament_index_python', 'ament_pep257',
    'builtin_interfaces', 'diagnostic_msgs', 'geometry_msgs', 'launch', 'launch_ros',
    'lifecycle_msgs', 'pinocchio', 'rcl_interfaces', 'rclpy', 'rosgraph_msgs',
    'rosidl_default_generators', 'rosidl_default_runtime', 'sensor_msgs', 'std_msgs',
    'std_srvs'}
PYTHON_KEYS = {
    'mcap-ros2-support', 'python3-matplotlib', 'python3-mypy', 'python3-numba', 'python3-numpy',
    'python3-pytest', 'python3-rosbags-pip', 'python3-scipy', 'python3-serial',
    'python3-websockets', 'python3-yaml'}


def test_every_dependency_key_exists() -> None:
    manifests = sorted(SRC.glob('*/package.xml'))
    workspace = {ElementTree.parse(path).getroot().findtext('name') for path in manifests}
    assert len(workspace) == 8
    unknown = []
    for path in manifests:
        for element in ElementTree.parse(path).getroot():
            if element.tag.endswith('depend') and element.text.strip() not in (
                    workspace | ROS_PACKAGES | PYTHON_KEYS):
                unknown.append(f'{path.parent.name}: {element.text.strip()}')
    assert not unknown, f'not a rosdep key (look it up, or say in the README what to pip ' \
                        f'install): {unknown}'
