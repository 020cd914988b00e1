"""The stack's node base classes create endpoints without rclpy's default event handlers."""

from fes_common.nodes import LifecycleNode, Node
import pytest
from rclpy.context import Context
from rclpy.event_handler import EventHandler, SubscriptionEventCallbacks
import rclpy.node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64


def event_handlers(node: rclpy.node.Node) -> int:
    return sum(isinstance(waitable, EventHandler) for waitable in node.waitables)


def node_with_endpoints(cls: type, context: Context) -> rclpy.node.Node:
    """A node on simulated time (rclpy's /clock subscription) with a publisher and a subscription."""
    node = cls(f'{cls.__name__.lower()}_endpoints', context=context,
               parameter_overrides=[Parameter('use_sim_time', value=True)])
    node.create_publisher(Float64, 'out', 10)
    node.create_subscription(Float64, 'in', lambda msg: None, 10)
    return node


def test_rclpy_gives_every_endpoint_default_handlers(rclpy_context: Context) -> None:
    node = node_with_endpoints(rclpy.node.Node, rclpy_context)
    try:
        # Two per endpoint: out, in, /clock and /parameter_events.
        assert event_handlers(node) == 8
    finally:
        node.destroy_node()


@pytest.mark.parametrize('cls', [Node, LifecycleNode])
def test_the_stack_s_nodes_have_only_the_handlers_they_ask_for(cls: type,
                                                               rclpy_context: Context) -> None:
    node = node_with_endpoints(cls, rclpy_context)
    try:
        assert event_handlers(node) == 0
        node.create_subscription(Float64, 'watched', lambda msg: None, 10,
                                 event_callbacks=SubscriptionEventCallbacks(
                                     liveliness=lambda event: None, use_default_callbacks=False))
        assert event_handlers(node) == 1
    finally:
        node.destroy_node()
