"""Node processes: stopped quietly at any moment; stop_all signals every one before waiting."""

import pathlib
import time
from typing import List, Optional

from fes_common.processes import NodeProcess, stop_all
import pytest


class RecordingProcess:
    """Stands in for a NodeProcess: records the calls stop_all makes, in order."""

    def __init__(self, name: str, calls: List[str], code: int) -> None:
        self.name, self.calls, self.code = name, calls, code

    def request_stop(self) -> None:
        self.calls.append(f'signal {self.name}')

    def stop(self, timeout_s: float = 5.0) -> Optional[int]:
        self.calls.append(f'wait {self.name} {timeout_s}')
        return self.code


def test_all_are_signalled_first_then_waited_for_in_order() -> None:
    calls: List[str] = []
    processes = [RecordingProcess(name, calls, code) for name, code in (('a', 0), ('b', -2))]
    assert stop_all(processes, timeout_s=3.0) == [0, -2]
    assert calls == ['signal a', 'signal b', 'wait a 3.0', 'wait b 3.0']


# Shared objects a node process maps early in its imports (numpy's core, rclpy's bindings).
IMPORT_MARKS = ('_multiarray_umath', '_rclpy_pybind11')


@pytest.mark.graph
def test_a_node_stopped_while_it_still_imports_leaves_no_traceback(
        ros_env: dict, tmp_path: pathlib.Path) -> None:
    log = tmp_path / 'supervisor.log'
    with NodeProcess('fes_control', 'supervisor', ros_env, log_path=str(log)) as node:
        # Stopped while Python imports the node (its first compiled extension is loaded; the
        # node's own signal handling comes after every import).
        maps = pathlib.Path(f'/proc/{node.process.pid}/maps')
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and node.process.poll() is None and not any(
                name in maps.read_text() for name in IMPORT_MARKS):
            time.sleep(0.001)
    assert node.process.returncode is not None
    assert 'Traceback' not in log.read_text(), log.read_text()
