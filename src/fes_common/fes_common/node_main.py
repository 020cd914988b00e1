"""The Jazzy main loop shared by every node executable of the stack."""

from typing import Callable, List, Optional

from fes_common.ros_env import default_to_localhost_discovery
import rclpy
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node


def run_node(make_node: Callable[[], Node], args: Optional[List[str]] = None,
             executor: Optional[Executor] = None) -> None:
    """
    Init rclpy, build the node, spin it until shutdown, then clean up (ros2/demos idiom).

    ``make_node`` is called after ``rclpy.init`` so that a bad parameter file fails while the node
    is being built, with the parameter's name in the exception, and still shuts rclpy down.
    """
    default_to_localhost_discovery()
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
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
