"""
A parameter file written by the tuning command loads unchanged in the controller node.

The node is built (not spun) with ``--ros-args --params-file params.yaml``, as
``./fes run fes_control controller`` would start it: every parameter the file sets is the
node's declared value, and the sitting-down controller it runs is the tuned ONZOFF on both
legs. Both a file written here and the tuned files kept under docs/sweeps/.
"""

import pathlib

from fes_bringup.sweeps import search_space, tune
from fes_control.controller_node import ControllerNode
from fes_control.controllers.factory import default_parameter_file, read_parameter_files
import pytest
import rclpy

pytestmark = pytest.mark.slow
BASE = read_parameter_files([default_parameter_file()])
QUICK = ['--candidates', '2', '--trials', '2', '--batch', '2', '--seed', '4',
         '--re-extension-deg', '90', '--no-validation', '--in-process', '--quiet']


# The tuned files kept in the repository (docs/sweeps/<run>/params.yaml).
KEPT = sorted((pathlib.Path(__file__).resolve().parents[3] / 'docs' / 'sweeps').glob(
    '*/params.yaml'))


def check_node_loads(path: pathlib.Path, domain_id: int) -> dict:
    """Build the controller node on ``path``; return the searched values it runs."""
    values = read_parameter_files([path])
    rclpy.init(args=['--ros-args', '--params-file', str(path)], domain_id=domain_id)
    try:
        node = ControllerNode()
        try:
            for key, value in values.items():
                assert node.get_parameter(key).value == value, key
            assert node.switch.sit_down.name == 'onzoff'
            tuned = tune.base_params(values, search_space.search_space('onzoff'))
            for leg, law in node.switch.sit_down.laws.items():
                assert law.p['zone_width_deg_s'] == tuned['onzoff.zone_width_deg_s'], leg
                assert law.p['max_velocity_deg_s'] == tuned['onzoff.max_velocity_deg_s'], leg
                assert law.stages.seat_knee_deg == tuned['sit_down.seat_knee_deg'], leg
            return tuned
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


# A value the search leaves alone, away from the node's default (002's 0.5 s): the written file
# must carry it and the node must run it, whichever candidate wins.
START = """/**:
  ros__parameters:
    onzoff:
      left: {buckle1_ramp_s: 0.4}
      right: {buckle1_ramp_s: 0.4}
"""


def test_the_controller_node_loads_a_file_the_command_just_wrote(
        tmp_path: pathlib.Path, ros_domain_id: int) -> None:
    start = tmp_path / 'start.yaml'
    start.write_text(START)
    output = tmp_path / 'tuned'
    assert tune.main(['--output', str(output), '--params-file', str(default_parameter_file()),
                      '--params-file', str(start)] + QUICK) == 0
    assert BASE['onzoff.left.buckle1_ramp_s'] == 0.5
    check_node_loads(output / 'params.yaml', ros_domain_id)
    rclpy.init(args=['--ros-args', '--params-file', str(output / 'params.yaml')],
               domain_id=ros_domain_id)
    try:
        node = ControllerNode()
        try:
            assert [law.p['buckle1_ramp_s'] for law in node.switch.sit_down.laws.values()] \
                == [0.4, 0.4]
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


@pytest.mark.parametrize('path', KEPT, ids=[p.parent.name for p in KEPT])
def test_the_controller_node_loads_the_kept_tuned_files(path: pathlib.Path,
                                                        ros_domain_id: int) -> None:
    check_node_loads(path, ros_domain_id)
    assert 'command: ./fes run fes_bringup tune_sit_down' in path.read_text()
