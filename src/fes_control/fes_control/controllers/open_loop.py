"""
The open-loop patterns of 002 (II.D): the standing-up ramp, the sitting-down ramp, and a hold.

Standing up: "stimulation of the quadriceps muscles in open-loop control with a ramped up stimulus
until standing upright is achieved"; the gluteals are "ramped from zero to maximum towards the end
of the standing up phase". Sitting down, strategy /1/: "simple ramping down of the pulsewidth of
the stimulated muscle groups". The hold keeps the hand-over levels unchanged: the standing pattern
run open-loop when the knee angles cannot be trusted (the README's safety table).
"""

from typing import Dict, Mapping

from fes_common.contract import ANY_DEVICE_MAX_PULSE_WIDTH_US as MAX_PULSE_WIDTH_US
from fes_control.controllers.bilateral import LegLaw, LegLevels
from fes_control.controllers.channels import MUSCLES
from fes_control.controllers.params import ControllerConfigError, leg_key, ParamSpec
from fes_control.controllers.ramp import ramp

STAND_UP_SPECS = (
    ParamSpec('ramp_time_s', 2.0, 0.2, 10.0,
              'time of the quadriceps ramp from the hand-over level to its maximum, s '
              '(002 II.D gives no value; chosen)'),
    ParamSpec('quadriceps_max_us', 320.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width at the end of the ramp, us (002 III.B: 320 us)'),
    ParamSpec('gluteal_max_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'gluteal pulse width at the end of the ramp, us (002 III.B: 250 us)'),
    ParamSpec('gluteal_ramp_start_s', 1.0, 0.0, 10.0,
              'time after the start at which the gluteal ramp begins; it ends with the '
              'quadriceps ramp (002 II.D: "towards the end of the standing up phase"), s'),
)

OPEN_LOOP_SIT_DOWN_SPECS = (
    ParamSpec('ramp_time_s', 2.0, 0.1, 10.0,
              'time of the ramp of every channel from the standing level to zero, s '
              '(002 II.D strategy /1/ gives no value; chosen)'),
)


class StandUpRamp(LegLaw):
    """Quadriceps ramp to maximum, gluteal ramp in the last part, hamstrings to zero."""

    needs_knee = False

    def __init__(self, params: Mapping[str, float], leg: str = 'left') -> None:
        if params['gluteal_ramp_start_s'] >= params['ramp_time_s']:
            raise ControllerConfigError(
                leg_key('stand_up', leg, 'gluteal_ramp_start_s'),
                f"must be less than ramp_time_s ({params['ramp_time_s']} s)")
        self.p = dict(params)

    def step(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the ramp levels ``elapsed_s`` into standing up (the knee is not used)."""
        duration = self.p['ramp_time_s']
        glut_start = self.p['gluteal_ramp_start_s']
        return {
            'quadriceps': ramp(self.start['quadriceps'], self.p['quadriceps_max_us'],
                               elapsed_s, duration),
            'gluteal': ramp(self.start['gluteal'], self.p['gluteal_max_us'],
                            elapsed_s - glut_start, duration - glut_start),
            'hamstrings': ramp(self.start['hamstrings'], 0.0, elapsed_s, duration),
        }


class RampToZero(LegLaw):
    """Every muscle ramps from its hand-over level to zero over a set time."""

    needs_knee = False

    def __init__(self, ramp_time_s: float) -> None:
        self.ramp_time_s = float(ramp_time_s)

    def step(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the ramp-down levels ``elapsed_s`` after the hand-over (the knee is not used)."""
        return {muscle: ramp(self.start[muscle], 0.0, elapsed_s, self.ramp_time_s)
                for muscle in MUSCLES}


class Hold(LegLaw):
    """Keep the hand-over levels: the standing pattern, open-loop."""

    needs_knee = False

    def step(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> Dict:
        """Return the hand-over levels unchanged."""
        return dict(self.start)
