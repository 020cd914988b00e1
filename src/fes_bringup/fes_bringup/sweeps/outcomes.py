"""
What a sit-down trial achieved, read from its batch trace: one function per outcome measure.

- ``seat_contact_velocity_deg_s``: the knee angular velocity as the seat starts to carry
  weight (the trace's ``at_seat_contact``), the faster of the two knees: what the buttocks
  meet (002 II: "the final knee angular velocities should be limited in order to protect the
  insensate tissues of the buttocks").
- ``knee_end_velocity_deg_s``: 002's measure (III.C), the left knee's angular velocity as
  SitDown is entered (both knees at the SitDown angle), NaN if it never is.
- ``peak_seat_force_n``: the largest vertical seat force.
- ``re_extension_deg``: how far a knee went back towards extension after it had flexed,
  between the sit-down request and seating (the largest drop below its running maximum of
  flexion), the larger of the two knees.
- ``seated``: 1 if the trial ended seated (batch: seat carrying weight, knee settled), else 0.

Every measure returns NaN where it is undefined (no seat contact, no SitDown).
"""

import math
from typing import Dict

from fes_common.contract import JOINT_NAMES
from fes_control.controllers.phases import SIT_DOWN, STANDING
from fes_plant_sim import batch
import numpy as np

KNEES = tuple(name for name in JOINT_NAMES if name.startswith('knee_'))


def knee_end_velocity_deg_s(trace: batch.Trace, knee: str = 'knee_left') -> float:
    """Return the knee velocity (deg/s) of the first period in SIT_DOWN, or NaN if none."""
    for index, phase in enumerate(trace.phase):
        if phase == SIT_DOWN:
            return math.degrees(float(trace.velocities[knee][index]))
    return math.nan


def seat_contact_velocity_deg_s(trace: batch.Trace) -> float:
    """Return the faster knee's angular velocity (deg/s) at seat contact, NaN without one."""
    speeds = [trace.at_seat_contact(knee) for knee in KNEES]
    if any(speed is None for speed in speeds):
        return math.nan
    return math.degrees(max(abs(speed) for speed in speeds))


def peak_seat_force_n(trace: batch.Trace) -> float:
    """Return the largest vertical force (N) the seat exerted on the patient, NaN if no trial."""
    return trace.peak_seat_force_n() if len(trace.t) else math.nan


def sit_down_window(trace: batch.Trace) -> slice:
    """Return the periods from the sit-down request (first period after STANDING) to seated."""
    start = next((i for i, phase in enumerate(trace.phase) if phase != STANDING), len(trace.t))
    end = len(trace.t)
    if trace.seated_at_s is not None:
        end = min(end, int(np.searchsorted(trace.t, trace.seated_at_s)) + 1)
    return slice(start, end)


def re_extension_deg(trace: batch.Trace) -> float:
    """Return the largest return of a knee towards extension during the descent, deg."""
    window = sit_down_window(trace)
    worst = 0.0
    for knee in KNEES:
        angle = trace.angles[knee][window]
        if angle.size:
            worst = max(worst, float(np.max(np.maximum.accumulate(angle) - angle)))
    return math.degrees(worst)


def sit_down_outcomes(trace: batch.Trace) -> Dict[str, float]:
    """Return every measure above for one trial."""
    return {
        'seated': 1.0 if trace.seated_at_s is not None else 0.0,
        'seat_contact_velocity_deg_s': seat_contact_velocity_deg_s(trace),
        'knee_end_velocity_deg_s': knee_end_velocity_deg_s(trace),
        'peak_seat_force_n': peak_seat_force_n(trace),
        're_extension_deg': re_extension_deg(trace),
    }
