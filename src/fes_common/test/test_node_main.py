"""run_node: the shared main loop ends cleanly when shutdown lands inside a callback."""

import os
import signal

from fes_common.node_main import run_node
import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import Empty


class PublishesAfterShutdown(Node):
    """A timer that shuts the context down and then publishes, as a Ctrl-C mid-callback does."""

    def __init__(self) -> None:
        super().__init__('publishes_after_shutdown')
        self.publisher = self.create_publisher(Empty, 'ticks', 10)
        self.timer = self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        rclpy.shutdown()
        self.publisher.publish(Empty())   # raises: the context is no longer valid


class FailsInCallback(Node):
    """A timer whose callback raises while the context is still running."""

    def __init__(self) -> None:
        super().__init__('fails_in_callback')
        self.timer = self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        raise ValueError('a real bug')


def test_a_publish_interrupted_by_shutdown_is_not_a_failure(ros_domain_id: int) -> None:
    run_node(PublishesAfterShutdown, args=[])
    assert not rclpy.ok()


def test_a_callback_error_while_running_still_propagates(ros_domain_id: int) -> None:
    with pytest.raises(ValueError, match='a real bug'):
        run_node(FailsInCallback, args=[])
    assert not rclpy.ok()


def test_a_bad_node_construction_propagates_and_shuts_down(ros_domain_id: int) -> None:
    def make_node() -> Node:
        raise ValueError('parameter gain_p: must be positive')

    with pytest.raises(ValueError, match='gain_p'):
        run_node(make_node, args=[])
    assert not rclpy.ok()


class SignalledMidCallback(Node):
    """A timer callback that receives SIGINT part-way through its work, as Ctrl-C may land."""

    completed = False   # set by the callback once its work is done

    def __init__(self) -> None:
        super().__init__('signalled_mid_callback')
        self.timer = self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        total = 0
        for value in range(100000):   # Python runs signal handlers between these bytecodes
            total += value
        SignalledMidCallback.completed = total > 0


def test_ctrl_c_lets_the_callback_in_progress_finish(ros_domain_id: int) -> None:
    pytest_handler = signal.getsignal(signal.SIGINT)
    SignalledMidCallback.completed = False
    run_node(SignalledMidCallback, args=[])
    assert SignalledMidCallback.completed   # no KeyboardInterrupt half-way through
    assert not rclpy.ok()
    assert signal.getsignal(signal.SIGINT) is pytest_handler
