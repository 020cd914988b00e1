"""
The standing controllers of 002 (II.D): the knee-angle PID and the Knee Extension Controller.

002 uses a PID in the UK tests (after [25]) and the Knee Extension Controller (KEC) of WALK! [10]
in the German tests, and gives neither's equations; the gluteals are "kept constant during
standing". Choices made here, each a parameter:
- PID: quadriceps pulse width = base + kp * e + ki * integral(e) + kd * knee velocity, where
  e = knee angle - set point (flexion positive, so more flexion asks for more quadriceps), clamped
  to [min, max], with conditional integration (no wind-up while saturated) and the integral
  initialised at the hand-over so that the first output equals the hand-over level (bumpless).
- KEC: two quadriceps levels with hysteresis on the knee angle: the high level when the knee
  flexes past the threshold, the low level once it is back below threshold - hysteresis.
"""

from typing import Mapping, Optional

from fes_common.contract import ANY_DEVICE_MAX_PULSE_WIDTH_US as MAX_PULSE_WIDTH_US
from fes_control.controllers.bilateral import LegLaw, LegLevels
from fes_control.controllers.params import ControllerConfigError, leg_key, ParamSpec
from fes_control.controllers.params import require_order

PID_SPECS = (
    ParamSpec('knee_setpoint_deg', 5.0, -5.0, 30.0,
              'knee angle the PID holds, deg flexion (chosen: near full extension)'),
    ParamSpec('kp_us_per_deg', 8.0, 0.0, 100.0, 'proportional gain, us per deg'),
    ParamSpec('ki_us_per_deg_s', 4.0, 0.0, 100.0, 'integral gain, us per (deg s)'),
    ParamSpec('kd_us_s_per_deg', 0.5, 0.0, 20.0, 'derivative gain on knee velocity, us per deg/s'),
    ParamSpec('quadriceps_base_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width at zero error and zero integral, us'),
    ParamSpec('quadriceps_min_us', 150.0, 0.0, MAX_PULSE_WIDTH_US,
              'lowest quadriceps pulse width while standing, us'),
    ParamSpec('quadriceps_max_us', 320.0, 0.0, MAX_PULSE_WIDTH_US,
              'highest quadriceps pulse width while standing, us (002 III.B: 320 us)'),
    ParamSpec('gluteal_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'gluteal pulse width, constant while standing, us (002 III.B: 250 us)'),
)

KEC_SPECS = (
    ParamSpec('flexion_threshold_deg', 10.0, 0.0, 40.0,
              'knee flexion above which the quadriceps go to the high level, deg'),
    ParamSpec('hysteresis_deg', 3.0, 0.0, 20.0,
              'the quadriceps return to the low level below threshold - hysteresis, deg'),
    ParamSpec('quadriceps_low_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width while the knee is extended, us'),
    ParamSpec('quadriceps_high_us', 320.0, 0.0, MAX_PULSE_WIDTH_US,
              'quadriceps pulse width while the knee flexes, us (002 III.B: 320 us)'),
    ParamSpec('gluteal_us', 250.0, 0.0, MAX_PULSE_WIDTH_US,
              'gluteal pulse width, constant while standing, us (002 III.B: 250 us)'),
)


def clamp(value: float, low: float, high: float) -> float:
    """Return ``value`` limited to [low, high]."""
    return min(max(value, low), high)


class KneePid(LegLaw):
    """PID on one knee angle driving the quadriceps; gluteal constant, hamstrings off."""

    def __init__(self, params: Mapping[str, float], leg: str = 'left') -> None:
        require_order(leg_key('pid', leg, 'quadriceps_max_us'), params['quadriceps_min_us'],
                      params['quadriceps_max_us'], 'quadriceps_min_us must be below it')
        self.p = dict(params)
        self.integral: Optional[float] = None
        self._last_elapsed = 0.0

    def reset(self, start: LegLevels) -> None:
        """Start from the hand-over levels; the integral is set on the first step."""
        super().reset(start)
        self.integral = None
        self._last_elapsed = 0.0

    def step(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the PID's quadriceps level and the constant gluteal level."""
        p = self.p
        error = knee_deg - p['knee_setpoint_deg']
        fixed = p['quadriceps_base_us'] + p['kp_us_per_deg'] * error \
            + p['kd_us_s_per_deg'] * knee_velocity_deg_s
        if self.integral is None:
            # Bumpless transfer: choose the integral that reproduces the hand-over level.
            target = clamp(self.start['quadriceps'], p['quadriceps_min_us'],
                           p['quadriceps_max_us'])
            ki = p['ki_us_per_deg_s']
            self.integral = (target - fixed) / ki if ki > 0.0 else 0.0
        else:
            dt = max(elapsed_s - self._last_elapsed, 0.0)
            unclamped = fixed + p['ki_us_per_deg_s'] * self.integral
            saturated_high = unclamped >= p['quadriceps_max_us'] and error > 0.0
            saturated_low = unclamped <= p['quadriceps_min_us'] and error < 0.0
            if not (saturated_high or saturated_low):
                self.integral += error * dt
        self._last_elapsed = elapsed_s
        output = fixed + p['ki_us_per_deg_s'] * self.integral
        return {
            'quadriceps': clamp(output, p['quadriceps_min_us'], p['quadriceps_max_us']),
            'hamstrings': 0.0,
            'gluteal': p['gluteal_us'],
        }


class KneeExtensionController(LegLaw):
    """Two quadriceps levels switched on the knee angle with hysteresis."""

    def __init__(self, params: Mapping[str, float], leg: str = 'left') -> None:
        if params['quadriceps_low_us'] > params['quadriceps_high_us']:
            raise ControllerConfigError(leg_key('kec', leg, 'quadriceps_low_us'),
                                        'must not exceed quadriceps_high_us')
        self.p = dict(params)
        self.high = True

    def reset(self, start: LegLevels) -> None:
        """Start at the high level: the hand-over comes from the end of standing up."""
        super().reset(start)
        self.high = True

    def step(self, elapsed_s: float, knee_deg: float, knee_velocity_deg_s: float) -> LegLevels:
        """Return the quadriceps level of the hysteresis switch and the constant gluteal level."""
        p = self.p
        if knee_deg >= p['flexion_threshold_deg']:
            self.high = True
        elif knee_deg <= p['flexion_threshold_deg'] - p['hysteresis_deg']:
            self.high = False
        level = p['quadriceps_high_us'] if self.high else p['quadriceps_low_us']
        return {'quadriceps': level, 'hamstrings': 0.0, 'gluteal': p['gluteal_us']}
