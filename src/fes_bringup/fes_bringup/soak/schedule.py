"""
The soak's fault schedule: which fault, when, in a fixed rotation.

Plain Python. Faults come every ``every_s`` seconds after ``first_s``, in the order of
``FAULT_KINDS`` (then again), so a 30-minute soak injects each many times and a short one each
once when ``duration >= first_s + len(FAULT_KINDS) * every_s``. The e-stop comes last in the
rotation: its recovery needs both the supervisor and the stimulator.
"""

from dataclasses import dataclass
from typing import List, Sequence

FAULT_KINDS = ('corrupt_replies', 'drop_acks', 'sensor_unplug', 'controller_restart', 'estop')


@dataclass
class ScheduledFault:
    """One fault to inject at ``at_s`` seconds after the soak started."""

    at_s: float
    kind: str


def fault_schedule(duration_s: float, first_s: float, every_s: float,
                   kinds: Sequence[str] = FAULT_KINDS) -> List[ScheduledFault]:
    """Return the faults of a soak of ``duration_s`` seconds, rotating through ``kinds``."""
    if every_s <= 0.0:
        raise ValueError(f'every_s must be positive, not {every_s}')
    unknown = set(kinds) - set(FAULT_KINDS)
    if unknown or not kinds:
        raise ValueError(f'fault kinds must be some of {FAULT_KINDS}, not {list(kinds)}')
    faults = []
    at = first_s
    index = 0
    while at < duration_s:
        faults.append(ScheduledFault(at, kinds[index % len(kinds)]))
        index += 1
        at += every_s
    return faults
