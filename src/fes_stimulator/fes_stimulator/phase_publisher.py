"""A publisher of ``phase`` under the supervisor's contract, for benchmarks and tests."""

from typing import Tuple

from fes_common.contract import PHASE_LIVELINESS_ASSERT_S
from fes_common.qos import PHASE_QOS
from fes_msgs.msg import Phase
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.timer import Timer


def create_phase_publisher(node: Node) -> Tuple[Publisher, Timer]:
    """
    Return a ``phase`` publisher on PHASE_QOS and the timer of ``node`` asserting its liveliness.

    The stimulator hears only a phase publisher that offers the liveliness lease, and lets the
    output rise only while it sees it alive (docs/contracts.md); a steady timer of ``node``
    asserts it, as the supervisor does.
    """
    publisher = node.create_publisher(Phase, 'phase', PHASE_QOS)
    timer = node.create_timer(PHASE_LIVELINESS_ASSERT_S, publisher.assert_liveliness,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    return publisher, timer
