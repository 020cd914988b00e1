"""
The base classes of the stack's nodes: rclpy's, without its default QoS-event handlers.

rclpy gives every publisher and subscription two event handlers by default (incompatible QoS,
incompatible type: a warning when a mismatched endpoint appears). Each is a waitable that the
executor adds to, and checks in, every wait: with the dozen endpoints of a node (its own, the
``/clock`` subscription of simulated time, ``/parameter_events``) they are most of what a node
spends per wake-up at 100 Hz (``./fes bench loop`` prints the CPU per node). The stack's nodes
therefore create their endpoints without them; handlers a node asks for by name (the phase
subscriptions' liveliness and incompatible-QoS reactions) are kept. A mismatched endpoint is still
reported by the other side (``ros2 topic echo`` and user nodes keep the defaults), and every QoS
of the stack has one home, ``fes_common.qos``.
"""

from typing import Any, Optional

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
import rclpy.lifecycle
import rclpy.node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription


class WithoutDefaultEventHandlers:
    """Endpoints with only the event handlers asked for (none unless ``event_callbacks`` says)."""

    def create_publisher(self, *args: Any,
                         event_callbacks: Optional[PublisherEventCallbacks] = None,
                         **kwargs: Any) -> Publisher:
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(*args, event_callbacks=event_callbacks, **kwargs)

    def create_subscription(self, *args: Any,
                            event_callbacks: Optional[SubscriptionEventCallbacks] = None,
                            **kwargs: Any) -> Subscription:
        if event_callbacks is None:
            event_callbacks = SubscriptionEventCallbacks(use_default_callbacks=False)
        return super().create_subscription(*args, event_callbacks=event_callbacks, **kwargs)


class Node(WithoutDefaultEventHandlers, rclpy.node.Node):
    """rclpy's Node; its endpoints (its own and rclpy's) without default event handlers."""


class LifecycleNode(WithoutDefaultEventHandlers, rclpy.lifecycle.Node):
    """rclpy's lifecycle Node; its endpoints without default event handlers."""
