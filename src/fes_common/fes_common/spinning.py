"""
Spinning nodes in the background and waiting on a condition, for tests and benchmarks.

No pytest here: benchmarks use these too. The pytest fixtures are in ``fes_common.testing``.
"""

import threading
import time
from typing import Callable, List

from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node


class SpinningExecutor:
    """
    A single-threaded executor spinning the given nodes in a background thread.

    Single-threaded: rclpy's MultiThreadedExecutor spends most of a core re-polling entities
    whose callbacks are in flight, which starved the nodes under test on a 2-core machine
    (a lockstep graph ran 4 times slower than real time). Tests call services and wait on
    futures from their own thread, so one spinning thread is enough.
    """

    def __init__(self, context: Context, nodes: List[Node]) -> None:
        self.executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            self.executor.add_node(node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)

    def __enter__(self) -> 'SpinningExecutor':
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop spinning and wait for the thread (idempotent): the nodes are then safe to edit."""
        self.executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=5.0)


def wait_for(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.01) -> bool:
    """Poll ``predicate`` until it is true or ``timeout_s`` passes; return its last value."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(poll_s)
    return bool(predicate())
