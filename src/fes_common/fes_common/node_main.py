"""The Jazzy main loop shared by every node executable of the stack."""

import ctypes
import os
import signal
import sys
from typing import Callable, List, Optional

from fes_common.parameters import ParameterError, reject_undeclared_overrides
from fes_common.processes import PARENT_PID_VARIABLE
from fes_common.ros_env import default_to_localhost_discovery
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# How often the spin loop looks at the stop flag, s: the latency of Ctrl-C. Python runs a signal
# handler only between bytecodes, so the executor must come back from its wait this often.
STOP_POLL_S = 0.1
# Exit status of a node whose parameters are wrong (a configuration error, not a crash).
EXIT_BAD_PARAMETERS = 2
# prctl(2) option: the signal the kernel sends this process when its parent dies.
PR_SET_PDEATHSIG = 1


def stop_with_parent(stop: 'StopRequest') -> None:
    """
    If a session or test started this node (fes_common.processes), stop when it dies.

    The node runs in a process group of its own, so a terminal's Ctrl-C or hang-up reaches only
    its parent; SIGTERM from the kernel on the parent's death stops it the normal way.
    """
    parent = os.environ.get(PARENT_PID_VARIABLE, '')
    if not parent.isdigit() or not sys.platform.startswith('linux'):
        return
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if os.getppid() != int(parent):
        stop.requested = True   # the parent died before the request was in place


class StopRequest:
    """
    SIGINT/SIGTERM handler that only records the request.

    The node stops after the callback in progress, with its context still valid, so that its
    clean-up (destroy_node: a last Stop to the device, the end of a recording) can still log and
    publish. rclpy's own handlers would shut the context down at once, and every log line or
    publish after that fails ("Failed to publish log message to rosout", RCLError); Python's
    default handler would raise KeyboardInterrupt inside the callback, part-way through a record
    being written to a file or a packet to the stimulator.
    """

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: object) -> None:
        self.requested = True


def run_node(make_node: Callable[[], Node], args: Optional[List[str]] = None,
             make_executor: Callable[[], Executor] = SingleThreadedExecutor) -> None:
    """
    Init rclpy, build the node, spin it until asked to stop, then clean up (ros2/demos idiom).

    ``make_node`` is called after ``rclpy.init`` so that a bad parameter file fails while the node
    is being built; a parameter the node does not declare is refused by name too. Either ends the
    process with an error line naming the parameter and status EXIT_BAD_PARAMETERS. The executor
    (``make_executor``, after the node) is rclpy's SingleThreadedExecutor unless a node's
    executable chooses another.
    """
    default_to_localhost_discovery()
    stop = StopRequest()
    previous = {signum: signal.signal(signum, stop) for signum in STOP_SIGNALS}
    stop_with_parent(stop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor: Optional[Executor] = None
    interrupted = False
    try:
        try:
            node = make_node()
            reject_undeclared_overrides(node)
        except (ParameterError, ParameterException) as error:
            get_logger('fes').error(f'bad parameters: {error}')
            raise SystemExit(EXIT_BAD_PARAMETERS) from None
        executor = make_executor()
        executor.add_node(node)
        while not stop.requested and node.context.ok():
            executor.spin_once(timeout_sec=STOP_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if node is None or node.context.ok():
            raise
        # Something shut the context down while a callback was still using it (a timer's
        # publish raises "context is invalid"): the node is stopping, not failing.
        interrupted = True
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if interrupted:
        print('a callback was interrupted by shutdown', file=sys.stderr)
