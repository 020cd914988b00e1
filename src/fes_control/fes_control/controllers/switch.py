"""
The controller of the current phase, with bumpless hand-over and exactly one active source.

This is the controller node's algorithm (and half of the batch session controller). Which
controller runs in FAULT follows the safety behaviour (docs/architecture.md), from the phase the
fault interrupted (fes_msgs/Phase ``previous_phase``): while standing up or standing, the standing
pattern is held open-loop; while sitting down (or after a sit-down request in FAULT), every
channel ramps open-loop to zero; a stimulator fault or e-stop gives zero.
"""

from typing import Dict, Mapping, Tuple

from fes_control.controllers.bilateral import BilateralController
from fes_control.controllers.factory import ControllerConfig, load_config, make_channel_map
from fes_control.controllers.factory import make_fault_hold, make_fault_ramp_down, make_idle
from fes_control.controllers.factory import make_sit_down, make_stand_up, make_standing
from fes_control.controllers.phases import FAULT, SIT_DOWN_PHASES, SITTING
from fes_control.controllers.phases import STANDING, STANDING_PHASES, STANDING_UP
import numpy as np


class PhaseSwitch:
    """Run the controller of the current phase; hand the last output over on every switch."""

    def __init__(self, cfg: ControllerConfig) -> None:
        channel_map = make_channel_map(cfg)
        self.controllers: Dict[str, BilateralController] = {}
        for controller in (make_idle(channel_map), make_stand_up(cfg, channel_map),
                           make_standing(cfg, channel_map), make_sit_down(cfg, channel_map),
                           make_fault_hold(channel_map), make_fault_ramp_down(cfg, channel_map)):
            self.controllers[controller.name] = controller
        self.stand_up = self.controllers['stand_up_ramp']
        self.stand_up_levels = cfg.groups['stand_up']
        self.standing = self.controllers[cfg.standing_strategy]
        self.sit_down = self.controllers[cfg.sit_down_strategy]
        self.active: BilateralController = self.controllers['idle']
        self.phase = SITTING
        self.previous_phase = SITTING
        self.switches = 0

    def reset(self) -> None:
        """Return to SITTING with zero output."""
        for controller in self.controllers.values():
            controller.reset()
        self.active = self.controllers['idle']
        self.phase = self.previous_phase = SITTING

    def controller_for(self, phase: int, previous_phase: int,
                       stimulator_blocked: bool = False) -> BilateralController:
        """Return the controller that must run in ``phase``."""
        if phase == STANDING_UP:
            return self.stand_up
        if phase == STANDING:
            return self.standing
        if phase in SIT_DOWN_PHASES:
            return self.sit_down
        if phase == FAULT and not stimulator_blocked:
            if previous_phase in STANDING_PHASES:
                return self.controllers['fault_hold']
            if previous_phase in SIT_DOWN_PHASES or previous_phase == FAULT:
                return self.controllers['fault_ramp_down']
        return self.controllers['idle']

    def set_phase(self, phase: int, previous_phase: int, stimulator_blocked: bool = False) -> bool:
        """Select the controller of ``phase``; return True if the active controller changed."""
        self.phase, self.previous_phase = phase, previous_phase
        target = self.controller_for(phase, previous_phase, stimulator_blocked)
        if target is self.active:
            return False
        # Bumpless: the new controller starts from the levels the old one last produced.
        levels = dict(self.active.levels)
        if target is self.controllers['idle']:
            levels = dict.fromkeys(levels, 0.0)
        target.handover(levels)
        self.active = target
        self.switches += 1
        return True

    def start_standing(self) -> None:
        """Start STANDING as if standing up had just ended (batch trials that start upright)."""
        self.reset()
        self.set_phase(STANDING_UP, SITTING)
        # The end of the ramp: quadriceps and gluteal at their maxima, hamstrings off.
        self.active.levels = {(muscle, leg): self.stand_up_levels[leg].get(f'{muscle}_max_us', 0.0)
                              for muscle, leg in self.active.levels}
        self.set_phase(STANDING, STANDING_UP)

    @property
    def needs_knee(self) -> bool:
        """Return True if the active controller needs a valid knee sample to run."""
        return self.active.needs_knee

    def step(self, t_s: float, angles_rad: Mapping[str, float],
             velocities_rad_s: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        """Run the active controller on one sample."""
        return self.active.step(t_s, angles_rad, velocities_rad_s)


def phase_switch(parameters: Mapping[str, object]) -> PhaseSwitch:
    """Build the controller node's phase switch from its flat parameters (a replay factory)."""
    return PhaseSwitch(load_config(parameters))
