"""Both nodes refuse NaN and infinity in every numeric parameter, naming it (in-process)."""

from contextlib import contextmanager
import math
from typing import Iterator, List, Tuple

from fes_control.controller_node import ControllerNode
from fes_control.supervisor_node import SupervisorNode
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

NODES = {'controller': ControllerNode, 'supervisor': SupervisorNode}


@contextmanager
def started(name: str, domain_id: int, overrides: List[Tuple[str, str]]) -> Iterator[Node]:
    """Build a node with command-line parameter overrides (as --ros-args -p would)."""
    args = ['--ros-args']
    for parameter, value in overrides:
        args += ['-p', f'{parameter}:={value}']
    # No signal handlers: they would outlive this test in the pytest process.
    rclpy.init(args=args, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = NODES[name]()
        try:
            yield node
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize('name', sorted(NODES))
def test_every_double_parameter_has_a_finite_range(name: str, ros_domain_id: int) -> None:
    with started(name, ros_domain_id, []) as node:
        names = node.list_parameters([], 0).names
        descriptors = [d for d in node.describe_parameters(names)
                       if d.type == ParameterType.PARAMETER_DOUBLE]
        assert len(descriptors) > 5
        for descriptor in descriptors:
            ranges = descriptor.floating_point_range
            assert ranges, descriptor.name         # rclpy refuses NaN and inf outside a range
            assert math.isfinite(ranges[0].from_value) and math.isfinite(ranges[0].to_value)
            assert descriptor.read_only, descriptor.name


@pytest.mark.parametrize('value', ['.nan', '.inf', '-.inf'])
@pytest.mark.parametrize('name, parameter', [
    ('controller', 'onzoff.left.zone_width_deg_s'), ('controller', 'supervisor_lost_hold_s'),
    ('supervisor', 'stand_up_timeout_s'), ('supervisor', 'sit_down.right.seat_knee_deg')])
def test_a_non_finite_value_stops_the_node_with_its_name(name: str, parameter: str, value: str,
                                                         ros_domain_id: int) -> None:
    with pytest.raises(InvalidParameterValueException, match=parameter.replace('.', r'\.')):
        with started(name, ros_domain_id, [(parameter, value)]):
            pass
