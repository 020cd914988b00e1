"""
What every sitting-down strategy of 002 shares: the knee thresholds and the final ramp to zero.

002 divides sitting down into Buckle1 (until the knees unlock at angle A), Buckle2 (the controlled
lowering) and SitDown (from angle B, "all stimulation levels ramp down to zero within a
predetermined time"). The On/Off controller has the same two angles (its points B and C), so all
three strategies share them here, per leg: the knee end velocity the experiment compares is then
measured at the same knee angle for every strategy. Each leg moves through the
stages on its own knee angle, and a stage once entered is kept (latched), so noise around a
threshold cannot make a leg step back.
"""

from typing import Mapping

from fes_control.controllers.bilateral import LegLaw, LegLevels
from fes_control.controllers.channels import MUSCLES
from fes_control.controllers.params import leg_key, ParamSpec, require_order
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, SIT_DOWN
from fes_control.controllers.ramp import ramp

SIT_DOWN_SPECS = (
    ParamSpec('unlock_knee_deg', 10.0, 0.0, 30.0,
              'knee angle at which the knees count as unlocked and Buckle2 starts, deg '
              '(002: ONZOFF point A and On/Off point B, 0-10 deg; Figs. 4, 7: 10 deg)'),
    ParamSpec('seat_knee_deg', 80.0, 50.0, 100.0,
              'knee angle at which SitDown starts, deg (002: ONZOFF point B 80-90 deg, Fig. 7: '
              '80 deg; On/Off point C 70-90 deg)'),
    ParamSpec('ramp_down_s', 0.5, 0.05, 5.0,
              'time of the SitDown ramp of every channel to zero, s (002 gives no value; chosen)'),
)


class SitDownStages:
    """The latched sit-down stage of one leg from its knee angle: BUCKLE1, BUCKLE2, SIT_DOWN."""

    def __init__(self, unlock_knee_deg: float, seat_knee_deg: float, leg: str = 'left') -> None:
        require_order(leg_key('sit_down', leg, 'seat_knee_deg'), unlock_knee_deg,
                      seat_knee_deg, 'must be greater than unlock_knee_deg')
        self.unlock_knee_deg = unlock_knee_deg
        self.seat_knee_deg = seat_knee_deg
        self.stage = BUCKLE1

    def reset(self) -> None:
        """Start again at BUCKLE1."""
        self.stage = BUCKLE1

    def update(self, knee_deg: float) -> int:
        """Advance the stage on the knee angle (never back) and return it."""
        if self.stage == BUCKLE1 and knee_deg >= self.unlock_knee_deg:
            self.stage = BUCKLE2
        if self.stage == BUCKLE2 and knee_deg >= self.seat_knee_deg:
            self.stage = SIT_DOWN
        return self.stage


class SitDownLaw(LegLaw):
    """A sitting-down law: Buckle1 and Buckle2 from the subclass, then the shared SitDown ramp."""

    def __init__(self, sit_down: Mapping[str, float], leg: str = 'left') -> None:
        self.stages = SitDownStages(sit_down['unlock_knee_deg'], sit_down['seat_knee_deg'], leg)
        self.ramp_down_s = sit_down['ramp_down_s']
        self.levels: LegLevels = dict.fromkeys(MUSCLES, 0.0)
        self._seat_t = 0.0
        self._seat_levels: LegLevels = dict(self.levels)

    @property
    def stage(self) -> int:
        """Return where this leg is: fes_msgs/Phase BUCKLE1, BUCKLE2 or SIT_DOWN."""
        return self.stages.stage

    def reset(self, start: LegLevels) -> None:
        """Start at Buckle1 from the hand-over levels."""
        super().reset(start)
        self.stages.reset()
        self.levels = dict(start)

    def step(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the levels of this leg's current stage."""
        before = self.stages.stage
        stage = self.stages.update(knee_deg)
        if stage == SIT_DOWN:
            if before != SIT_DOWN:
                self._seat_t = elapsed_s
                self._seat_levels = dict(self.levels)
            self.levels = {muscle: ramp(self._seat_levels[muscle], 0.0,
                                        elapsed_s - self._seat_t, self.ramp_down_s)
                           for muscle in MUSCLES}
        elif stage == BUCKLE2:
            self.levels = self.buckle2(elapsed_s, knee_deg, knee_velocity_deg_s)
        else:
            self.levels = self.buckle1(elapsed_s, knee_deg, knee_velocity_deg_s)
        return dict(self.levels)

    def buckle1(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the levels before the knees unlock."""
        raise NotImplementedError

    def buckle2(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the levels of the controlled lowering."""
        raise NotImplementedError


class OpenLoopSitDown(SitDownLaw):
    """002 strategy /1/: every channel ramps from the standing level to zero, whatever the knee."""

    def __init__(self, sit_down: Mapping[str, float], params: Mapping[str, float],
                 leg: str = 'left') -> None:
        super().__init__(sit_down, leg)
        self.ramp_time_s = params['ramp_time_s']

    def _ramp(self, elapsed_s: float) -> LegLevels:
        return {muscle: ramp(self.start[muscle], 0.0, elapsed_s, self.ramp_time_s)
                for muscle in MUSCLES}

    def buckle1(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the open-loop ramp."""
        return self._ramp(elapsed_s)

    def buckle2(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the open-loop ramp (the stages only mark where the knee is)."""
        return self._ramp(elapsed_s)
