"""The Jazzy main loop shared by every node executable of the stack."""

import signal
from typing import Callable, List, Optional

from fes_common.ros_env import default_to_localhost_discovery
import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import uninstall_signal_handlers

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _stop_requested(signum: int, frame: object) -> None:
    """
    Python-level handler of SIGINT/SIGTERM: do nothing more.

    rclpy's C handler, which runs first and chains to this one, has already woken the executor
    and shut the context down; spinning ends after the callback in progress. Python's default
    handler would instead raise KeyboardInterrupt inside that callback, part-way through a
    record being written to a file or a packet to the stimulator.
    """


def run_node(make_node: Callable[[], Node], args: Optional[List[str]] = None,
             executor: Optional[Executor] = None) -> None:
    """
    Init rclpy, build the node, spin it until shutdown, then clean up (ros2/demos idiom).

    ``make_node`` is called after ``rclpy.init`` so that a bad parameter file fails while the node
    is being built, with the parameter's name in the exception, and still shuts rclpy down.
    """
    default_to_localhost_discovery()
    previous = {signum: signal.signal(signum, _stop_requested) for signum in STOP_SIGNALS}
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        if executor is None:
            rclpy.spin(node)
        else:
            executor.add_node(node)
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if node is None or node.context.ok():
            raise
        # The signal shut the context down while a callback was still using it (a timer's
        # publish raises "context is invalid"): the node is stopping as asked, not failing.
        node.get_logger().info('a callback was interrupted by shutdown')
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        # try_shutdown leaves rclpy's handlers installed, chained to ours: take both away.
        uninstall_signal_handlers()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
