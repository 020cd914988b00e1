"""
The On/Off sitting-down controller of 002 (II.D.1, after Mulder et al. [18]).

"Maximum (On) or minimum (Off) quadriceps muscle activation according to a linear switching line
in state-space of knee angle against knee angular velocity", the line given by its Ox
intersection (point A, 90-100 deg) and its gradient (-1.8 to -2.2 1/s). With knee angle theta
(deg, flexion positive) and knee angular velocity omega (deg/s, positive while the knee flexes,
as the person sits down), the line is omega_line(theta) = gradient * (theta - ox). Above it
(omega >= omega_line: descending faster than the line allows) is ON, below it OFF. 002 leaves
which side the line itself belongs to open: here the line is ON (brake when in doubt).

Before the knees unlock (point B) the quadriceps go to their Off level over ``release_s``, so
the knees can buckle, and the hamstrings may be stimulated briefly to unlock them ("Sometimes
there is a need to unlock the knees at the beginning of sitting down by briefly stimulating the
hamstrings"): ``hamstrings_unlock_us`` for ``hamstrings_unlock_s`` (0 s = no unlock pulse). The
gluteals ramp to zero over ``gluteal_ramp_s`` ("ramped down to zero during the sitting down
phase ... in open-loop", 002 II.D).

The controller "exits when the knee angles indicate sitting (point 'C', 70 to 90 deg)": from
``exit_knee_deg`` every channel goes to zero over ``exit_ramp_s`` (default 0 s: 002 III.A, "as
sitting is approached ... the stimulation is switched off"). The SitDown phase
itself starts at the angle all strategies share (``sit_down.seat_knee_deg``, ONZOFF's B), where
the knee end velocity is measured, so with Fig. 4's C = 70 deg and Fig. 7's B = 80 deg the last
10 deg of an On/Off descent are unstimulated, as in 002's Figs. 4 and 5.
"""

from typing import Mapping, Optional, Tuple

from fes_common.contract import ANY_DEVICE_MAX_PULSE_WIDTH_US as MAX_PULSE_WIDTH_US
from fes_control.controllers.bilateral import LegLevels
from fes_control.controllers.params import ControllerConfigError, leg_key, ParamSpec
from fes_control.controllers.ramp import ramp
from fes_control.controllers.sit_down import SitDownLaw

ONOFF_SPECS = (
    ParamSpec('ox_deg', 100.0, 60.0, 130.0,
              'knee angle where the switching line crosses zero velocity, deg (002: point A, '
              '90-100 deg; Fig. 4: 100 deg)'),
    ParamSpec('gradient_1_s', -2.0, -5.0, -0.5,
              'gradient of the switching line, 1/s (002: -1.8 to -2.2; Fig. 4: -2)'),
    ParamSpec('quadriceps_on_us', 320.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width in the On region, us (002 III.B: 320 us)'),
    ParamSpec('quadriceps_off_us', 0.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width in the Off region, us (002: minimum, 0)'),
    ParamSpec('release_s', 0.2, 0.0, 5.0,
              'time for the quadriceps to fall from the standing level to the Off level at the '
              'start of sitting down, s (002 gives no value; chosen)'),
    ParamSpec('hamstrings_unlock_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'hamstrings pulse width of the optional unlock pulse, us (002 III.B: 250 us)'),
    ParamSpec('hamstrings_unlock_s', 0.0, 0.0, 2.0,
              'duration of the optional hamstrings unlock pulse, s (0 = none)'),
    ParamSpec('gluteal_ramp_s', 1.0, 0.0, 10.0,
              'time of the open-loop gluteal ramp to zero, s (002 gives no value; chosen)'),
    ParamSpec('exit_knee_deg', 70.0, 50.0, 100.0,
              'knee angle where the controller exits and every channel ramps to zero, deg '
              '(002: point C, 70-90 deg; Fig. 4: 70 deg); at most sit_down.seat_knee_deg'),
    ParamSpec('exit_ramp_s', 0.0, 0.0, 5.0,
              'time of the ramp to zero from C, s (0: switched off, 002 III.A: "as sitting is '
              'approached ... the stimulation is switched off")'),
)


def switching_line_deg_s(knee_deg: float, ox_deg: float, gradient_1_s: float) -> float:
    """Return the knee angular velocity of the On/Off switching line at ``knee_deg``, deg/s."""
    return gradient_1_s * (knee_deg - ox_deg)


class OnOffSitDown(SitDownLaw):
    """On/Off on one leg's knee state (knee angle, knee angular velocity)."""

    def __init__(self, sit_down: Mapping[str, float], params: Mapping[str, float],
                 leg: str = 'left') -> None:
        super().__init__(sit_down, leg)
        if params['quadriceps_off_us'] > params['quadriceps_on_us']:
            raise ControllerConfigError(leg_key('onoff', leg, 'quadriceps_off_us'),
                                        'must not exceed quadriceps_on_us')
        if params['exit_knee_deg'] > sit_down['seat_knee_deg']:
            raise ControllerConfigError(leg_key('onoff', leg, 'exit_knee_deg'),
                                        f'must not exceed sit_down.{leg}.seat_knee_deg '
                                        f"({sit_down['seat_knee_deg']} deg)")
        self.p = dict(params)
        self._exit: Optional[Tuple[float, LegLevels]] = None

    def reset(self, start: LegLevels) -> None:
        """Start at Buckle1 from the hand-over levels, not yet exited."""
        super().reset(start)
        self._exit = None

    def _gluteal(self, elapsed_s: float) -> float:
        return ramp(self.start['gluteal'], 0.0, elapsed_s, self.p['gluteal_ramp_s'])

    def _hamstrings(self, elapsed_s: float) -> float:
        return self.p['hamstrings_unlock_us'] if elapsed_s < self.p['hamstrings_unlock_s'] else 0.0

    def buckle1(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Release the quadriceps to Off, with the optional hamstrings unlock pulse."""
        return {
            'quadriceps': ramp(self.start['quadriceps'], self.p['quadriceps_off_us'],
                               elapsed_s, self.p['release_s']),
            'hamstrings': self._hamstrings(elapsed_s),
            'gluteal': self._gluteal(elapsed_s),
        }

    def buckle2(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return On or Off quadriceps from the side of the switching line; past C, the ramp."""
        if self._exit is None and knee_deg >= self.p['exit_knee_deg']:
            self._exit = (elapsed_s, dict(self.levels))
        if self._exit is not None:
            t_exit, levels = self._exit
            return {muscle: ramp(level, 0.0, elapsed_s - t_exit, self.p['exit_ramp_s'])
                    for muscle, level in levels.items()}
        line = switching_line_deg_s(knee_deg, self.p['ox_deg'], self.p['gradient_1_s'])
        on = knee_velocity_deg_s >= line
        return {
            'quadriceps': self.p['quadriceps_on_us'] if on else self.p['quadriceps_off_us'],
            'hamstrings': self._hamstrings(elapsed_s),
            'gluteal': self._gluteal(elapsed_s),
        }
