"""
The ONZOFF (ON-ZONE-OFF) sitting-down controller of 002 (II.D.2), per leg.

Buckle1: "stimulation levels to the quadriceps and gluteal muscles ramp down to a minimum and,
simultaneously, the hamstring muscles ramp up to maximum in a set time; these levels are then
maintained" until the knee reaches point A. The gluteals' minimum is taken as their constant
Buckle2 level, so Buckle2 starts without a gluteal step (002 gives no gluteal minimum).

Buckle2: two second-order switching curves in the (knee angle theta, knee angular velocity
omega) plane. 002 defines the curve by its maximum velocity C (110-130 deg/s) and its Ox
intersections D (-10..0 deg) and E (90-100 deg), and the zone by its width Zw (30-70 deg/s),
without the equations. Chosen here:
- the switching curve is the parabola through (D, 0) and (E, 0) with its vertex C at the
  midpoint: omega_c(theta) = 4 C (theta - D) (E - theta) / (E - D)^2;
- the ZONE is the band between omega_c + f Zw and omega_c - (1 - f) Zw, a constant width Zw in
  the velocity direction ("depending of actual position into the zone in the velocity
  direction"); f = ``zone_above_fraction``, default 0: the zone lies below the curve, so the
  curve's maximum velocity C is the velocity above which the quadriceps are fully ON (f = 0.5
  centres the zone on the curve, f = 1 puts it above);
- ON above the zone (quadriceps maximum, hamstrings minimum), OFF below it (quadriceps minimum,
  hamstrings maximum), and in the ZONE both graded linearly with the position s in [0, 1]
  from the lower to the upper bound: quadriceps = min + s (max - min), hamstrings =
  max - s (max - min); the gluteals are constant.
"""

from typing import Mapping, Tuple

from fes_common.contract import ANY_DEVICE_MAX_PULSE_WIDTH_US as MAX_PULSE_WIDTH_US
from fes_control.controllers.bilateral import LegLevels
from fes_control.controllers.params import ControllerConfigError, leg_key, ParamSpec
from fes_control.controllers.params import require_order
from fes_control.controllers.ramp import ramp
from fes_control.controllers.sit_down import SitDownLaw

ONZOFF_SPECS = (
    ParamSpec('buckle1_ramp_s', 0.5, 0.0, 5.0,
              'Buckle1 ramp time (quadriceps and gluteal down, hamstrings up), s '
              '(002: "in a set time"; no value given, chosen)'),
    ParamSpec('max_velocity_deg_s', 120.0, 20.0, 300.0,
              'maximum knee angular velocity of the switching curve, deg/s (002: point C, '
              '110-130 deg/s; Fig. 7: 120)'),
    ParamSpec('ox_low_deg', -10.0, -40.0, 30.0,
              'lower Ox intersection of the switching curve, deg (002: point D, -10..0 deg; '
              'Fig. 7: -10)'),
    ParamSpec('ox_high_deg', 100.0, 60.0, 150.0,
              'upper Ox intersection of the switching curve, deg (002: point E, 90-100 deg; '
              'Fig. 7: 100)'),
    ParamSpec('zone_width_deg_s', 70.0, 5.0, 200.0,
              'width of the ZONE in the velocity direction, deg/s (002: Zw, 30-70 deg/s, '
              'upper end for spastic patients; Fig. 7: 70)'),
    ParamSpec('zone_above_fraction', 0.0, 0.0, 1.0,
              'share of the zone above the switching curve (0: zone below the curve, 0.5: '
              'centred, 1: above; 002 does not say, chosen 0)'),
    ParamSpec('quadriceps_max_us', 320.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width in ON, us (002 III.B: 320 us)'),
    ParamSpec('quadriceps_min_us', 0.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width in OFF and at the end of Buckle1, us (002: minimum)'),
    ParamSpec('hamstrings_max_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'hamstrings pulse width in OFF and at the end of Buckle1, us (002 III.B: 250 us)'),
    ParamSpec('hamstrings_min_us', 0.0, 0.0, MAX_PULSE_WIDTH_US,
              'hamstrings pulse width in ON, us (002: minimum)'),
    ParamSpec('gluteal_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'gluteal pulse width, constant in Buckle2, us (002 III.B: 250 us)'),
)


def switching_curve_deg_s(knee_deg: float, max_velocity_deg_s: float, ox_low_deg: float,
                          ox_high_deg: float) -> float:
    """Return the ONZOFF switching curve's knee angular velocity at ``knee_deg``, deg/s."""
    span = ox_high_deg - ox_low_deg
    return 4.0 * max_velocity_deg_s * (knee_deg - ox_low_deg) * (ox_high_deg - knee_deg) \
        / (span * span)


def zone_bounds_deg_s(knee_deg: float, p: Mapping[str, float]) -> Tuple[float, float]:
    """Return the (lower, upper) knee angular velocity of the ZONE at ``knee_deg``, deg/s."""
    curve = switching_curve_deg_s(knee_deg, p['max_velocity_deg_s'], p['ox_low_deg'],
                                  p['ox_high_deg'])
    width = p['zone_width_deg_s']
    above = p['zone_above_fraction']
    return curve - (1.0 - above) * width, curve + above * width


def zone_position(knee_deg: float, knee_velocity_deg_s: float, p: Mapping[str, float]) -> float:
    """Return 0 in OFF (below the zone), 1 in ON (above it), the linear position in the ZONE."""
    lower, upper = zone_bounds_deg_s(knee_deg, p)
    return min(max((knee_velocity_deg_s - lower) / (upper - lower), 0.0), 1.0)


class OnZoffSitDown(SitDownLaw):
    """ONZOFF on one leg's knee state: Buckle1 ramps, Buckle2 ON / ZONE / OFF, SitDown ramp."""

    def __init__(self, sit_down: Mapping[str, float], params: Mapping[str, float],
                 leg: str = 'left') -> None:
        super().__init__(sit_down, leg)
        require_order(leg_key('onzoff', leg, 'ox_high_deg'), params['ox_low_deg'],
                      params['ox_high_deg'], 'must be greater than ox_low_deg')
        for low, high in (('quadriceps_min_us', 'quadriceps_max_us'),
                          ('hamstrings_min_us', 'hamstrings_max_us')):
            if params[low] > params[high]:
                raise ControllerConfigError(leg_key('onzoff', leg, low), f'must not exceed {high}')
        for name in ('unlock_knee_deg', 'seat_knee_deg'):
            angle = sit_down[name]
            if not params['ox_low_deg'] < angle < params['ox_high_deg']:
                raise ControllerConfigError(
                    leg_key('sit_down', leg, name),
                    f'{angle} deg must lie between the ONZOFF Ox intersections '
                    f"({params['ox_low_deg']}, {params['ox_high_deg']}) deg")
        self.p = dict(params)

    def buckle1(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Ramp quadriceps and gluteal down, hamstrings up, over the set time; then hold."""
        duration = self.p['buckle1_ramp_s']
        return {
            'quadriceps': ramp(self.start['quadriceps'], self.p['quadriceps_min_us'],
                               elapsed_s, duration),
            'gluteal': ramp(self.start['gluteal'], self.p['gluteal_us'], elapsed_s, duration),
            'hamstrings': ramp(self.start['hamstrings'], self.p['hamstrings_max_us'],
                               elapsed_s, duration),
        }

    def buckle2(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return ON, ZONE (graded) or OFF levels from the knee state."""
        p = self.p
        # The controlled region lies between A and B (002 Fig. 7: "operating between 10 and
        # 80 deg"): a knee pushed back above A (below A in flexion) by the arms is judged by the
        # curve at A, so a standing knee at rest is OFF and sitting down resumes.
        theta = min(max(knee_deg, self.stages.unlock_knee_deg), self.stages.seat_knee_deg)
        s = zone_position(theta, knee_velocity_deg_s, p)
        return {
            'quadriceps': p['quadriceps_min_us'] + s * (p['quadriceps_max_us']
                                                        - p['quadriceps_min_us']),
            'hamstrings': p['hamstrings_max_us'] - s * (p['hamstrings_max_us']
                                                        - p['hamstrings_min_us']),
            'gluteal': p['gluteal_us'],
        }
