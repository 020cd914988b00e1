"""stop_all: every process is asked to stop before any is waited for."""

from typing import List, Optional

from fes_common.processes import stop_all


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
