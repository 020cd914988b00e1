"""
Closed-loop replay: a recorded session's requests re-enacted on a simulated patient.

An open-loop replay cannot say how a controller would have moved the patient. This runs the
stack's whole-session controller (supervisor and phase controllers,
fes_control.supervisor.session_controller) with any controller parameters in the loop of the
simulated patient (fes_plant_sim.batch), with the stand-up and sit-down requests at the times the
recorded session made them, and returns the outcome figures beside the recorded ones: the knee
end velocity (the knee angular velocity of the first sample in SIT_DOWN, as paper 002 III.C
measures it) per leg.
"""

import dataclasses
import math
from typing import Dict, List, Mapping, Optional

from fes_control.controllers.factory import load_config
from fes_control.controllers.params import LEGS
from fes_control.controllers.phases import BUCKLE1, SIT_DOWN, STANDING_UP
from fes_control.supervisor.session_controller import ScriptedRequest, SessionController
from fes_control.supervisor.state_machine import REQUEST_SIT_DOWN, REQUEST_STAND_UP
from fes_control.supervisor.state_machine import SUPERVISOR_SPECS, SupervisorConfig
from fes_plant_sim import batch
from fes_recording.replay.open_loop import Session

SETTLE_S = 2.0          # simulated time after the recorded session's end (chosen)


@dataclasses.dataclass
class Outcome:
    """Outcome figures of one session, recorded or simulated (None: never reached)."""

    knee_end_velocity_deg_s: Dict[str, Optional[float]]
    phase_entries_s: Dict[int, float]       # first time in each phase, from session start


def requests_from_recording(session: Session) -> List[tuple]:
    """
    Return [(t_s, request)] of the recorded session, t_s from its first sample.

    A request is dated by the first command computed in the phase it started (STANDING_UP for
    stand-up, BUCKLE1 for sit-down): what the controller node saw of it.
    """
    if not session.samples:
        return []
    start_ns = session.samples[0].stamp_ns
    requests = []
    for phase, request in ((STANDING_UP, REQUEST_STAND_UP), (BUCKLE1, REQUEST_SIT_DOWN)):
        stamps = sorted(c.stamp_ns for c in session.commands if c.phase == phase)
        if stamps:
            requests.append(((stamps[0] - start_ns) * 1e-9, request))
    return sorted(requests)


def recorded_outcome(session: Session) -> Outcome:
    """Return the knee end velocity of the recorded session (first sample in SIT_DOWN)."""
    start_ns = session.samples[0].stamp_ns if session.samples else 0
    entries: Dict[int, float] = {}
    for command in sorted(session.commands, key=lambda c: c.stamp_ns):
        entries.setdefault(command.phase, (command.stamp_ns - start_ns) * 1e-9)
    by_stamp = {s.stamp_ns: s for s in session.samples}
    first = min((c.stamp_ns for c in session.commands
                 if c.phase == SIT_DOWN and c.stamp_ns in by_stamp), default=None)
    velocities: Dict[str, Optional[float]] = dict.fromkeys(LEGS)
    if first is not None:
        velocities = {leg: math.degrees(by_stamp[first].velocities[f'knee_{leg}'])
                      for leg in LEGS}
    return Outcome(velocities, entries)


def simulate(session: Session, controller_parameters: Mapping[str, object],
             supervisor_parameters: Mapping[str, object], profile: object) -> Outcome:
    """Re-enact the recorded requests on the simulated ``profile`` with these parameters."""
    cfg = load_config(controller_parameters)
    thresholds = {spec.name: float(supervisor_parameters[spec.name])
                  for spec in SUPERVISOR_SPECS if spec.name in supervisor_parameters}
    supervisor_cfg = SupervisorConfig(sit_down=cfg.groups['sit_down'],
                                      fallback_ramp_down_s=cfg.fallback_ramp_down_s,
                                      calibrate_on_standing=False, **thresholds)
    script = [ScriptedRequest(t_s, request) for t_s, request in requests_from_recording(session)]
    controller = SessionController(cfg, supervisor_cfg, script=script)
    span_s = (session.samples[-1].stamp_ns - session.samples[0].stamp_ns) * 1e-9
    trace = batch.run_trial(profile, controller, span_s + SETTLE_S, posture='seated')
    entries: Dict[int, float] = {}
    for time_s, phase in zip(trace.t, trace.phase):
        entries.setdefault(int(phase), float(time_s))
    index = next((i for i, phase in enumerate(trace.phase) if phase == SIT_DOWN), None)
    velocities: Dict[str, Optional[float]] = dict.fromkeys(LEGS)
    if index is not None:
        velocities = {leg: math.degrees(float(trace.velocities[f'knee_{leg}'][index]))
                      for leg in LEGS}
    return Outcome(velocities, entries)


def format_outcomes(recorded: Outcome, simulated: Outcome, label: str) -> str:
    """Return the recorded and simulated outcome figures side by side."""
    def figure(value: Optional[float], unit: str) -> str:
        return f'{"not reached":>13s}' if value is None else f'{value:8.2f} {unit:4s}'
    lines = [f'closed loop on {label}:                     recorded      simulated']
    for leg in LEGS:
        lines.append(f'  knee end velocity {leg:5s}        '
                     f'{figure(recorded.knee_end_velocity_deg_s[leg], "deg/s")}  '
                     f'{figure(simulated.knee_end_velocity_deg_s[leg], "deg/s")}')
    for phase, name in ((STANDING_UP, 'STANDING_UP'), (BUCKLE1, 'BUCKLE1'),
                        (SIT_DOWN, 'SIT_DOWN')):
        lines.append(f'  {name + " entered at":30s}  '
                     f'{figure(recorded.phase_entries_s.get(phase), "s")}  '
                     f'{figure(simulated.phase_entries_s.get(phase), "s")}')
    return '\n'.join(lines)
