"""
A whole sit-stand-sit session as one controller (docs/contracts.md).

The supervisor plus the phase controllers, stepping on each sample, so a session runs in a batch
without ROS.

Requests come from a script of (time, request) pairs, and optionally SIT_DOWN a set time after
STANDING is reached; everything else (thresholds, faults, bumpless switching) is the same code the
supervisor and controller nodes run, in the same order as the lockstep graph (docs/contracts.md):
the phase the supervisor decides on a sample applies from the next sample on.
"""

from dataclasses import dataclass
from typing import List, Mapping, Optional, Sequence, Tuple

from fes_control.controllers.factory import ControllerConfig
from fes_control.controllers.phases import STANDING
from fes_control.controllers.switch import PhaseSwitch
from fes_control.supervisor.state_machine import REQUEST_SIT_DOWN, Supervisor, SupervisorConfig
import numpy as np


@dataclass
class ScriptedRequest:
    """A RequestTransition to make at ``t_s``."""

    t_s: float
    request: int


class SessionController:
    """Supervisor and phase controllers behind the contract's controller API."""

    name = 'session'

    def __init__(self, controller_cfg: ControllerConfig, supervisor_cfg: SupervisorConfig,
                 script: Sequence[ScriptedRequest] = (),
                 sit_after_standing_s: Optional[float] = None,
                 start_standing: bool = False) -> None:
        self.start_standing = start_standing
        self.supervisor = Supervisor(supervisor_cfg)
        self.switch = PhaseSwitch(controller_cfg)
        self.script = sorted(script, key=lambda item: item.t_s)
        self.sit_after_standing_s = sit_after_standing_s
        self.reset()

    @property
    def phase(self) -> int:
        """Return the supervisor's phase."""
        return self.supervisor.phase

    @property
    def source(self) -> str:
        """Return the name of the one active phase controller."""
        return self.switch.active.name

    def reset(self) -> None:
        """Start SITTING (or STANDING), stimulator armed (a batch run has no stimulator node)."""
        if self.start_standing:
            self.supervisor.reset(STANDING)
            self.switch.start_standing()
        else:
            self.supervisor.reset()
            self.switch.reset()
        self.supervisor.on_stimulator_state(0.0, None, False, True)
        self._tickets = {}
        for item in self.script:
            ticket, _ = self.supervisor.schedule(item.t_s, item.t_s, item.request)
            self._tickets[ticket] = item
        self._standing_since: Optional[float] = None
        self._sat = False
        self.log: List[Tuple[float, str, str]] = []

    def request(self, t_s: float, request: int) -> Tuple[bool, int, str]:
        """Make a RequestTransition now."""
        return self.supervisor.request(t_s, request)

    def step(self, t_s: float, angles_rad: Mapping[str, float],
             velocities_rad_s: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        """Run the controller of the phase decided on the previous sample, then the supervisor."""
        self.switch.set_phase(self.supervisor.phase, self.supervisor.previous_phase,
                              self.supervisor.stimulator_blocked)
        output = self.switch.step(t_s, angles_rad, velocities_rad_s)
        self.supervisor.sample(t_s, angles_rad)
        for ticket in sorted(set(self._tickets) & set(self.supervisor.outcomes)):
            item = self._tickets.pop(ticket)
            accepted, _, message = self.supervisor.outcomes.pop(ticket)
            self.log.append((t_s, 'request', f'{item.request}: {accepted}, {message}'))
        self._auto_sit(t_s)
        self.supervisor.drain_actions()  # calibration and e-stop forwarding need a graph
        return output

    def _auto_sit(self, t_s: float) -> None:
        if self.supervisor.phase != STANDING:
            return
        if self._standing_since is None:
            self._standing_since = t_s
        if self.sit_after_standing_s is not None and not self._sat \
                and t_s - self._standing_since >= self.sit_after_standing_s:
            self._sat = True
            self.supervisor.request(t_s, REQUEST_SIT_DOWN)
