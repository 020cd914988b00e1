"""
A parameter file written by the tuning command loads unchanged in the controller node.

The node is built (not spun) with ``--ros-args --params-file params.yaml``, as
``./fes run fes_control controller`` would start it: every parameter the file sets is the
node's declared value, and the sitting-down controller it runs is the tuned ONZOFF.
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


def test_the_controller_node_loads_the_tuned_file(tmp_path: pathlib.Path,
                                                  ros_domain_id: int) -> None:
    assert tune.main(['--output', str(tmp_path)] + QUICK) == 0
    path = tmp_path / 'params.yaml'
    values = read_parameter_files([path])
    rclpy.init(args=['--ros-args', '--params-file', str(path)], domain_id=ros_domain_id)
    try:
        node = ControllerNode()
        try:
            for key, value in values.items():
                assert node.get_parameter(key).value == value, key
            assert node.switch.sit_down.name == 'onzoff'
            best = tune.base_params(values, search_space.search_space('onzoff'))
            # The tuned zone width differs from the file it started from (002's 70 deg/s).
            assert best['onzoff.zone_width_deg_s'] != BASE['onzoff.left.zone_width_deg_s']
            law = node.switch.sit_down.laws['left']
            assert law.p['zone_width_deg_s'] == best['onzoff.zone_width_deg_s']
            assert law.stages.seat_knee_deg == best['sit_down.seat_knee_deg']
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()
