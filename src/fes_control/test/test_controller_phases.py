"""The plain phase constants are the fes_msgs/Phase and RequestTransition constants."""

from fes_control.controllers import phases
from fes_control.supervisor import state_machine
from fes_msgs.msg import Phase
from fes_msgs.srv import RequestTransition


def test_phase_constants_match_the_message() -> None:
    for value, name in phases.NAMES.items():
        assert getattr(Phase, name) == value


def test_request_constants_match_the_service() -> None:
    for value, name in state_machine.REQUEST_NAMES.items():
        assert getattr(RequestTransition.Request, name) == value
