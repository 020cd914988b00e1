"""The stack's node base classes create endpoints without rclpy's default event handlers."""

import time

from fes_common.nodes import LifecycleNode, Node
import pytest
from rclpy.context import Context
from rclpy.event_handler import EventHandler, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
import rclpy.node
from rclpy.parameter import Parameter
from rclpy.qos import QoSPolicyKind, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64


def event_handlers(node: rclpy.node.Node) -> int:
    return sum(isinstance(waitable, EventHandler) for waitable in node.waitables)


def node_with_endpoints(cls: type, context: Context) -> rclpy.node.Node:
    """Return a node on simulated time (the /clock subscription), a publisher, a subscription."""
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


def test_a_mismatched_endpoint_is_still_reported_by_the_other_side(
        rclpy_context: Context) -> None:
    ours = Node('quiet_publisher', context=rclpy_context)
    theirs = rclpy.node.Node('their_subscriber', context=rclpy_context)
    events = []
    try:
        ours.create_publisher(Float64, 'mismatched', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        theirs.create_subscription(Float64, 'mismatched', lambda msg: None, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(ours)
        executor.add_node(theirs)
        deadline = time.monotonic() + 10.0
        while not events and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        assert events and events[0].last_policy_kind == QoSPolicyKind.RELIABILITY
    finally:
        ours.destroy_node()
        theirs.destroy_node()
