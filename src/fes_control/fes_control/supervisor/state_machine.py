"""
The phase supervisor as a pure state machine (no ROS).

The phases of fes_msgs/Phase, the transitions of 002's application program, and the fault
behaviour of the README's safety table.

Transitions (t is the caller's clock, seconds; the nodes pass a sample's stamp):
- SITTING --STAND_UP request (knee signals valid, stimulator neither faulted nor e-stopped)-->
  STANDING_UP --both knees at or below ``upright_knee_deg``--> STANDING, with a calibration
  request ``calibration_delay_s`` later, once the hips and trunk have settled too (002 II.D:
  "Once the subject reaches the standing position an automatic calibration is made").
- STANDING_UP --knees not upright within ``stand_up_timeout_s``--> BUCKLE1 with an alarm: the
  stand-up has failed and the patient, part-way up, is sat down by the closed-loop sit-down
  controller rather than held at the full stand-up pattern or dropped.
- STANDING or STANDING_UP --SIT_DOWN request--> BUCKLE1 --each leg at its unlock angle--> BUCKLE2
  --each leg at its seat angle--> SIT_DOWN --after the SitDown ramp time--> SITTING. Each leg
  moves through the stages on its own knee (sit_down.SitDownStages, shared with the controllers);
  the phase is the stage of the leg furthest behind.
- Any phase --e-stop (own service, or the stimulator reporting its e-stop latch)--> ESTOP, the
  e-stop being forwarded to the stimulator. ESTOP --RESET, once the stimulator is re-armed-->
  SITTING.
- A stimulator fault (device or envelope fault on stim/state) --> FAULT with zero output.
- A sensor fault (knee sample stale, NaN or out of range, or a knee signal flagged on
  sensors/health) while standing up or standing --> FAULT holding the standing pattern
  open-loop, with an alarm; while sitting down --> FAULT with the open-loop ramp-down. In FAULT
  holding the standing pattern, a SIT_DOWN request starts the closed-loop sit-down if the knee
  signals are valid again, and the open-loop ramp-down (FAULT after FAULT) if not. RESET leaves
  FAULT for SITTING only once no standing pattern is held and the ramp-down is over.

Entering FAULT or ESTOP cancels the scheduled STAND_UP and RESET requests (a fault needs a fresh
decision); a scheduled SIT_DOWN stays. A SIT_DOWN asked while SITTING cancels the scheduled
STAND_UP requests (the operator changed their mind before the stand-up began); with none
scheduled it is refused.

Order within one sample (``sample``): the requests scheduled at or before the sample's time, then
the knee transitions, then the timed ones (stand-up timeout, SitDown ramp end, calibration). So
the phase after a sample depends only on the samples and the schedule, never on when a message
happened to arrive; docs/contracts.md says from which sample the controller applies it.
"""

from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from fes_control.controllers.factory import ControllerConfig, SCALAR_SPECS
from fes_control.controllers.params import check_value, ControllerConfigError, LEGS, ParamSpec
from fes_control.controllers.phases import BUCKLE1, BUCKLE2, ESTOP, FAULT, NAMES, SIT_DOWN
from fes_control.controllers.phases import SITTING, STANDING
from fes_control.controllers.phases import STANDING_PHASES, STANDING_UP
from fes_control.controllers.sit_down import SitDownStages

# fes_msgs/srv/RequestTransition constants.
REQUEST_STAND_UP = 1
REQUEST_SIT_DOWN = 2
REQUEST_RESET = 3
REQUEST_NAMES = {REQUEST_STAND_UP: 'STAND_UP', REQUEST_SIT_DOWN: 'SIT_DOWN',
                 REQUEST_RESET: 'RESET'}

ACTION_CALIBRATE = 'calibrate'
ACTION_ESTOP = 'emergency_stop'

SUPERVISOR_SPECS = (
    ParamSpec('upright_knee_deg', 10.0, 0.0, 30.0,
              'standing up ends when both knees are at or below this flexion, deg (002 II.D: '
              '"until standing upright is achieved"; chosen at the unlock angle of Fig. 7)'),
    ParamSpec('sensor_timeout_s', 0.1, 0.02, 2.0,
              'a knee sample older than this is stale, s (10 periods of the 100 Hz goniometer)'),
    ParamSpec('knee_min_deg', -20.0, -90.0, 0.0,
              'lowest plausible knee angle, deg (hyperextension beyond it is a sensor fault)'),
    ParamSpec('knee_max_deg', 140.0, 90.0, 180.0,
              'highest plausible knee angle, deg'),
    ParamSpec('calibration_delay_s', 1.0, 0.0, 10.0,
              'time in STANDING before the automatic calibration, s (the knees are straight '
              'when STANDING starts, the hips and trunk still settling; chosen)'),
    ParamSpec('stand_up_timeout_s', 5.0, 1.0, 30.0,
              'standing up that has not straightened both knees within this time is abandoned: '
              'alarm and closed-loop sit-down, s (chosen: the 2 s ramp and 3 s more at its '
              'maximum; must exceed the stand-up ramp time)'),
)
# Pending scheduled requests a supervisor keeps at most, and how far ahead one may be scheduled.
MAX_SCHEDULED_REQUESTS = 8
MAX_SCHEDULE_AHEAD_S = 60.0
KNEES = tuple(f'knee_{leg}' for leg in LEGS)


@dataclass
class SupervisorConfig:
    """Thresholds of the supervisor; ``sit_down`` is the controllers' per-leg sit-down table."""

    sit_down: Mapping[str, Mapping[str, float]]
    upright_knee_deg: float = 10.0
    sensor_timeout_s: float = 0.1
    knee_min_deg: float = -20.0
    knee_max_deg: float = 140.0
    calibration_delay_s: float = 1.0
    stand_up_timeout_s: float = 5.0
    fallback_ramp_down_s: float = 1.5
    stand_up_ramp_s: float = 2.0
    calibrate_on_standing: bool = True
    monitored_signals: Sequence[str] = KNEES

    def __post_init__(self) -> None:
        """Refuse NaN, infinity and out-of-range values, naming the parameter."""
        specs = {spec.name: spec for spec in SUPERVISOR_SPECS + SCALAR_SPECS}
        for name, spec in specs.items():
            setattr(self, name, check_value(name, getattr(self, name), spec))
        ramp = self.stand_up_ramp_s
        if isinstance(ramp, bool) or not isinstance(ramp, (int, float)) \
                or not math.isfinite(ramp) or ramp <= 0.0:
            raise ControllerConfigError('stand_up.ramp_time_s', f'expected a positive number, '
                                        f'got {ramp!r}')
        if self.stand_up_timeout_s <= ramp:
            raise ControllerConfigError(
                'stand_up_timeout_s', f'{self.stand_up_timeout_s} s must exceed the stand-up '
                f'ramp time ({ramp} s): the ramp must be allowed to finish')
        if self.knee_min_deg >= self.upright_knee_deg:
            raise ControllerConfigError('knee_min_deg', f'{self.knee_min_deg} must be below '
                                        f'upright_knee_deg ({self.upright_knee_deg})')


def supervisor_config(controllers: ControllerConfig, **values: Any) -> SupervisorConfig:
    """Return the supervisor's configuration from the controllers' and its own parameters."""
    ramp = max(controllers.groups['stand_up'][leg]['ramp_time_s'] for leg in LEGS)
    return SupervisorConfig(sit_down=controllers.groups['sit_down'], stand_up_ramp_s=ramp,
                            fallback_ramp_down_s=controllers.fallback_ramp_down_s, **values)


@dataclass
class Transition:
    """One phase change, as published on ``phase``."""

    t_s: float
    phase: int
    previous_phase: int
    reason: str


@dataclass
class ScheduledRequest:
    """A RequestTransition to apply at the first sample stamped at or after ``at_s``."""

    at_s: float
    kind: int
    ticket: int


@dataclass
class _Faults:
    sample_problem: Optional[str] = 'no knee sample yet'
    flagged: Dict[str, List[str]] = field(default_factory=dict)
    stimulator_fault: Optional[str] = None
    stimulator_estop: bool = False
    stimulator_armed: bool = False


def knee_sample_problem(angles_rad: Mapping[str, float], knee_min_deg: float,
                        knee_max_deg: float) -> Optional[str]:
    """Return what is wrong with a sample's knee angles (missing, NaN, out of range), or None."""
    for name in KNEES:
        if name not in angles_rad:
            return f'{name} missing from the sample'
        value = float(angles_rad[name])
        if not math.isfinite(value):
            return f'{name} is {value}'
        degrees = math.degrees(value)
        if not knee_min_deg <= degrees <= knee_max_deg:
            return f'{name} = {degrees:.1f} deg is outside [{knee_min_deg}, {knee_max_deg}] deg'
    return None


class Supervisor:
    """Decide the phase from requests, knee angles, e-stops and faults."""

    def __init__(self, cfg: SupervisorConfig) -> None:
        self.cfg = cfg
        self.stages = {leg: SitDownStages(cfg.sit_down[leg]['unlock_knee_deg'],
                                          cfg.sit_down[leg]['seat_knee_deg'], leg)
                       for leg in LEGS}
        self.sit_down_ramp_s = max(cfg.sit_down[leg]['ramp_down_s'] for leg in LEGS)
        self.reset()

    def reset(self, phase: int = SITTING) -> None:
        """
        Start in ``phase`` with no sample seen and the stimulator not yet armed.

        SITTING normally; STANDING for a batch sit-down trial that starts upright.
        """
        if phase not in (SITTING, STANDING):
            raise ValueError(f'a supervisor starts SITTING or STANDING, not {NAMES.get(phase)}')
        self.phase = phase
        self.previous_phase = phase
        self.reason = 'start'
        self.entered_t: Optional[float] = None
        self.faults = _Faults()
        self.last_sample_t: Optional[float] = None
        self.holding_standing = False
        self.calibration_due = False
        self.transitions: List[Transition] = []
        self.actions: List[str] = []
        self.alarms: List[str] = []
        self.scheduled: List[ScheduledRequest] = []
        self.outcomes: Dict[int, Tuple[bool, int, str]] = {}
        self._tickets = 0
        self.last_knees_deg: Dict[str, float] = {}
        self.counters = dict.fromkeys(
            ('samples', 'samples_out_of_order', 'requests_accepted', 'requests_refused',
             'requests_late', 'stand_up_timeouts'), 0)
        self.last_refusal = ''

    # -- state -----------------------------------------------------------------------------
    @property
    def sensor_fault(self) -> Optional[str]:
        """Return why the knee signals cannot be trusted, or None."""
        if self.faults.sample_problem:
            return self.faults.sample_problem
        for sensor, signals in sorted(self.faults.flagged.items()):
            if signals:
                return f"{sensor} flags {', '.join(signals)}"
        return None

    @property
    def stimulator_blocked(self) -> bool:
        """Return True while the stimulator reports a fault or its e-stop latch."""
        return self.faults.stimulator_fault is not None or self.faults.stimulator_estop

    def drain_actions(self) -> List[str]:
        """Return and clear the actions the node must carry out (calibrate, forward e-stop)."""
        actions, self.actions = self.actions, []
        return actions

    def _enter(self, t_s: float, phase: int, reason: str) -> None:
        self.previous_phase = self.phase
        self.phase = phase
        self.reason = reason
        self.entered_t = t_s
        self.transitions.append(Transition(t_s, phase, self.previous_phase, reason))
        if phase == BUCKLE1:
            for stages in self.stages.values():
                stages.reset()
        self.calibration_due = phase == STANDING and self.cfg.calibrate_on_standing
        if phase in (FAULT, ESTOP):
            self._cancel_scheduled(f'cancelled: the supervisor entered {NAMES[phase]}')

    def _cancel_scheduled(self, why: str,
                          kinds: Tuple[int, ...] = (REQUEST_STAND_UP, REQUEST_RESET)) -> int:
        """Refuse the scheduled requests of ``kinds`` (those that raise or unlatch); count them."""
        cancelled = [item for item in self.scheduled if item.kind in kinds]
        for item in cancelled:
            self.scheduled.remove(item)
            self.outcomes[item.ticket] = (False, self.phase, why)
            self.counters['requests_refused'] += 1
        return len(cancelled)

    # -- inputs ----------------------------------------------------------------------------
    def request(self, t_s: float, kind: int) -> Tuple[bool, int, str]:
        """Handle a RequestTransition now; return (accepted, phase after, message)."""
        outcome = self._request(t_s, kind)
        if outcome[0]:
            self.counters['requests_accepted'] += 1
        else:
            self.counters['requests_refused'] += 1
            self.last_refusal = outcome[2]
        return outcome

    def schedule(self, now_s: float, at_s: float, kind: int) -> Tuple[int, Optional[str]]:
        """
        Queue a request for the first sample stamped at or after ``at_s``.

        Return (ticket, None), the outcome appearing in ``outcomes[ticket]`` once applied, or
        (ticket, why it was refused at once: too many pending, too far ahead, not finite).
        """
        self._tickets += 1
        ticket = self._tickets
        problem = None
        if not math.isfinite(at_s):
            problem = f'request time {at_s} is not finite'
        elif at_s - now_s > MAX_SCHEDULE_AHEAD_S:
            problem = f'request time {at_s - now_s:.1f} s ahead (at most {MAX_SCHEDULE_AHEAD_S} s)'
        elif len(self.scheduled) >= MAX_SCHEDULED_REQUESTS:
            problem = f'{len(self.scheduled)} requests already pending'
        if problem is not None:
            self.counters['requests_refused'] += 1
            self.last_refusal = f'{REQUEST_NAMES.get(kind, kind)} refused: {problem}'
            return ticket, self.last_refusal
        if self.last_sample_t is not None and at_s <= self.last_sample_t:
            # Its sample has passed: applied at the next one (a lockstep run would not repeat).
            self.counters['requests_late'] += 1
        self.scheduled.append(ScheduledRequest(at_s, kind, ticket))
        return ticket, None

    def _apply_scheduled(self, t_s: float, due_s: float) -> None:
        """Apply, in order, every scheduled request whose time is at or before ``due_s``."""
        due = [item for item in self.scheduled if item.at_s <= due_s]
        self.scheduled = [item for item in self.scheduled if item.at_s > due_s]
        for item in due:
            self.outcomes[item.ticket] = self.request(t_s, item.kind)

    def _request(self, t_s: float, kind: int) -> Tuple[bool, int, str]:
        name = REQUEST_NAMES.get(kind)
        if name is None:
            return False, self.phase, f'unknown request {kind}'
        here = NAMES[self.phase]
        if kind == REQUEST_STAND_UP:
            if self.phase != SITTING:
                return False, self.phase, f'STAND_UP is only allowed from SITTING, not {here}'
            problem = self._not_ready()
            if problem:
                return False, self.phase, f'STAND_UP refused: {problem}'
            self._enter(t_s, STANDING_UP, 'stand-up requested')
            return True, self.phase, 'standing up: open-loop ramp'
        if kind == REQUEST_SIT_DOWN:
            return self._request_sit_down(t_s)
        return self._request_reset(t_s)

    def _not_ready(self) -> Optional[str]:
        if self.sensor_fault:
            return f'sensor fault ({self.sensor_fault})'
        if self.faults.stimulator_fault:
            return f'stimulator fault ({self.faults.stimulator_fault})'
        if self.faults.stimulator_estop:
            return 'stimulator e-stop latched'
        return None

    def _request_sit_down(self, t_s: float) -> Tuple[bool, int, str]:
        if self.phase in STANDING_PHASES:
            self._enter(t_s, BUCKLE1, 'sit-down requested')
            return True, self.phase, 'sitting down'
        if self.phase == FAULT and self.holding_standing:
            self.holding_standing = False
            if self.sensor_fault is None:
                self._enter(t_s, BUCKLE1, 'sit-down requested after a sensor fault cleared')
                return True, self.phase, 'sitting down, closed loop (knee signals valid again)'
            self._enter(t_s, FAULT, f'sit-down requested with a sensor fault ({self.sensor_fault})'
                        ': open-loop ramp-down')
            return True, self.phase, 'sitting down open-loop: every channel ramps to zero'
        if self.phase == SITTING:
            cancelled = self._cancel_scheduled('cancelled: SIT_DOWN asked while sitting',
                                               (REQUEST_STAND_UP,))
            if cancelled:
                return True, self.phase, f'staying seated: {cancelled} scheduled STAND_UP ' \
                    'cancelled'
        return False, self.phase, f'SIT_DOWN is not allowed in {NAMES[self.phase]}'

    def _request_reset(self, t_s: float) -> Tuple[bool, int, str]:
        if self.phase not in (FAULT, ESTOP):
            return False, self.phase, f'RESET is only allowed from FAULT or ESTOP, not ' \
                f'{NAMES[self.phase]}'
        if self.stimulator_blocked or not self.faults.stimulator_armed:
            return False, self.phase, 'RESET refused: re-arm the stimulator first'
        if self.phase == FAULT and self.holding_standing:
            return False, self.phase, 'RESET refused: the standing pattern is held; request ' \
                'SIT_DOWN first'
        if self.phase == FAULT and self.entered_t is not None \
                and t_s - self.entered_t < self.cfg.fallback_ramp_down_s:
            return False, self.phase, 'RESET refused: the open-loop ramp-down is not over'
        self._enter(t_s, SITTING, f'reset from {NAMES[self.phase]}')
        return True, self.phase, 'sitting'

    def emergency_stop(self, t_s: float, reason: str = 'emergency stop requested') -> None:
        """Enter ESTOP at once and ask the node to forward the e-stop to the stimulator."""
        self.actions.append(ACTION_ESTOP)
        self.holding_standing = False
        if self.phase != ESTOP:
            self._enter(t_s, ESTOP, reason)

    def sample(self, t_s: float, angles_rad: Mapping[str, float],
               problem: Optional[str] = None) -> None:
        """
        Take one joint_states sample stamped ``t_s``: what the nodes and a batch call per sample.

        The scheduled requests due by ``t_s``, then the knee transitions, then the timed ones. A
        sample stamped before the previous one is ignored (counted; equal stamps are fine: a
        sensor node stamps the frames of one serial read alike); ``problem`` marks a sample the
        caller found unusable (e.g. stamped in the future).
        """
        if self.last_sample_t is not None and t_s < self.last_sample_t:
            self.counters['samples_out_of_order'] += 1
            return
        self.counters['samples'] += 1
        self._apply_scheduled(t_s, t_s)
        self.on_joint_sample(t_s, angles_rad, problem)
        self.tick(t_s)

    def watchdog(self, t_s: float) -> None:
        """
        Between samples (a timer): the stale check, and requests overdue for want of a sample.

        A scheduled request whose time passed more than ``sensor_timeout_s`` ago without a
        sample is applied now (the samples have stopped: it meets the sensor fault).
        """
        self._check_stale(t_s)
        self._apply_scheduled(t_s, t_s - self.cfg.sensor_timeout_s)

    def on_joint_sample(self, t_s: float, angles_rad: Mapping[str, float],
                        problem: Optional[str] = None) -> None:
        """Take one joint_states sample: validity, then the knee-angle transitions."""
        if problem is None:
            problem = knee_sample_problem(angles_rad, self.cfg.knee_min_deg,
                                          self.cfg.knee_max_deg)
        self.faults.sample_problem = problem
        if problem is not None:
            self._check_sensor_fault(t_s)
            return
        self.last_sample_t = t_s
        if self.sensor_fault:
            self._check_sensor_fault(t_s)
            return
        knees = {leg: math.degrees(float(angles_rad[f'knee_{leg}'])) for leg in LEGS}
        self.last_knees_deg = knees
        if self.phase == STANDING_UP and all(
                knee <= self.cfg.upright_knee_deg for knee in knees.values()):
            self._enter(t_s, STANDING, 'upright: both knees at or below '
                        f'{self.cfg.upright_knee_deg} deg')
        elif self.phase in (BUCKLE1, BUCKLE2):
            stage = min(self.stages[leg].update(knees[leg]) for leg in LEGS)
            if self.phase == BUCKLE1 and stage >= BUCKLE2:
                self._enter(t_s, BUCKLE2, 'knees unlocked')
            if self.phase == BUCKLE2 and stage >= SIT_DOWN:
                self._enter(t_s, SIT_DOWN, 'knees at the seat angle')

    def on_sensor_health(self, t_s: float, sensor: str, flagged_signals: Sequence[str]) -> None:
        """Take a sensors/health report: the signals of ``sensor`` whose flags are not zero."""
        monitored = [name for name in flagged_signals if name in self.cfg.monitored_signals]
        self.faults.flagged[sensor] = monitored
        self._check_sensor_fault(t_s)

    def on_stimulator_state(self, t_s: float, fault: Optional[str], estop: bool,
                            armed: bool) -> None:
        """Take a stim/state report: fault text (None if none), e-stop latch, armed."""
        self.faults.stimulator_fault = fault
        self.faults.stimulator_estop = estop
        self.faults.stimulator_armed = armed
        if estop and self.phase != ESTOP:
            self.holding_standing = False
            self._enter(t_s, ESTOP, 'the stimulator reports its e-stop latch')
        elif fault and self.phase not in (ESTOP, FAULT):
            self.holding_standing = False
            self._enter(t_s, FAULT, f'stimulator fault: {fault}; output zero, re-arm needed')
        elif fault and self.phase == FAULT and self.holding_standing:
            # The standing pattern cannot be delivered any more: nothing is held.
            self.holding_standing = False
            self.alarms.append(f'stimulator fault while holding the standing pattern: {fault}')

    def tick(self, t_s: float) -> None:
        """Run the timed checks: stale signal, stand-up timeout, SitDown ramp end, calibration."""
        self._check_stale(t_s)
        if self.phase == STANDING_UP and self.entered_t is not None \
                and t_s - self.entered_t >= self.cfg.stand_up_timeout_s:
            self._stand_up_timed_out(t_s)
        if self.calibration_due and self.phase == STANDING and self.entered_t is not None \
                and t_s - self.entered_t >= self.cfg.calibration_delay_s:
            self.calibration_due = False
            self.actions.append(ACTION_CALIBRATE)
        if self.phase == SIT_DOWN and self.entered_t is not None \
                and t_s - self.entered_t >= self.sit_down_ramp_s:
            self._enter(t_s, SITTING, 'SitDown ramp complete')

    def _check_stale(self, t_s: float) -> None:
        if self.last_sample_t is not None and self.faults.sample_problem is None \
                and t_s - self.last_sample_t > self.cfg.sensor_timeout_s:
            self.faults.sample_problem = \
                f'knee samples stale ({t_s - self.last_sample_t:.3f} s since the last)'
        self._check_sensor_fault(t_s)

    def _stand_up_timed_out(self, t_s: float) -> None:
        knees = ', '.join(f'{leg} {self.last_knees_deg[leg]:.0f} deg'
                          for leg in LEGS if leg in self.last_knees_deg)
        message = f'stand-up timeout: knees not upright after ' \
            f'{self.cfg.stand_up_timeout_s:g} s ({knees}): closed-loop sit-down, alarm'
        self.counters['stand_up_timeouts'] += 1
        self.alarms.append(message)
        self._enter(t_s, BUCKLE1, message)

    def _check_sensor_fault(self, t_s: float) -> None:
        problem = self.sensor_fault
        if problem is None or self.phase in (SITTING, FAULT, ESTOP):
            return
        if self.phase in STANDING_PHASES:
            self.holding_standing = True
            message = f'sensor fault while standing ({problem}): standing pattern held ' \
                'open-loop, alarm'
        else:
            message = f'sensor fault while sitting down ({problem}): open-loop ramp-down'
        self.alarms.append(message)
        self._enter(t_s, FAULT, message)
