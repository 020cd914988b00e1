"""
The constants every package of the stack agrees on (docs/contracts.md), in one place, no rclpy.

Channel count and the default channel map, muscle groups and sides, joint names, phase names,
the serial protocols and each protocol's device limits (docs/protocols.md). Every other module
imports them from here; a test fails if one of them is written out anywhere else.
"""

from dataclasses import dataclass
from typing import Dict, Optional, Tuple

# --- stimulation channels ---------------------------------------------------------------------

NUM_CHANNELS = 8
MUSCLE_GROUPS: Tuple[str, ...] = ('quadriceps', 'hamstrings', 'gluteal')
SIDES: Tuple[str, ...] = ('left', 'right')
# Every muscle of the model, as '<group>_<side>', left side first.
MUSCLES: Tuple[str, ...] = tuple(f'{group}_{side}' for side in SIDES for group in MUSCLE_GROUPS)
NO_MUSCLE = 'none'
# Module A (channels 1-4) drives the left leg, module B (channels 5-8) the right, so a fault of
# one current source cannot take both legs down.
DEFAULT_CHANNEL_MUSCLES: Tuple[str, ...] = (
    'quadriceps_left', 'hamstrings_left', 'gluteal_left', NO_MUSCLE,
    'quadriceps_right', 'hamstrings_right', 'gluteal_right', NO_MUSCLE)

# --- joints (sensor_msgs/JointState names, rad; knee 0 = full extension, flexion positive) ----

JOINTS: Tuple[str, ...] = ('hip', 'knee', 'ankle')
JOINT_NAMES: Tuple[str, ...] = tuple(f'{joint}_{side}' for side in SIDES for joint in JOINTS)

# --- phases (the values of the fes_msgs/Phase constants; a test checks them) ------------------

SITTING = 0        # seated, no stimulation
STANDING_UP = 1    # open-loop stand-up ramp until upright
STANDING = 2       # upright, standing controller
BUCKLE1 = 3        # sit-down start: the knees unlock
BUCKLE2 = 4        # controlled descent
SIT_DOWN = 5       # near the seat: every channel ramps to zero
FAULT = 6          # a sensor or stimulator fault
ESTOP = 7          # emergency stop: output stopped, re-arm required
PHASE_NAMES: Tuple[str, ...] = ('SITTING', 'STANDING_UP', 'STANDING', 'BUCKLE1', 'BUCKLE2',
                                'SIT_DOWN', 'FAULT', 'ESTOP')
SIT_DOWN_PHASES: Tuple[int, ...] = (BUCKLE1, BUCKLE2, SIT_DOWN)
STANDING_PHASES: Tuple[int, ...] = (STANDING_UP, STANDING)


# The supervisor asserts the liveliness of its `phase` publisher (DDS MANUAL_BY_TOPIC) every
# PHASE_LIVELINESS_ASSERT_S on a steady clock, offering this lease; a reader that requests the
# same lease learns within it, in wall time, that the supervisor died or stalled.
PHASE_LIVELINESS_LEASE_S = 0.25
PHASE_LIVELINESS_ASSERT_S = 0.05


def phase_name(value: int) -> str:
    """Return the name of a phase value, or the number itself for an unknown value."""
    return PHASE_NAMES[value] if 0 <= value < len(PHASE_NAMES) else str(value)


# --- serial protocols and device limits (docs/protocols.md) ---------------------------------

SCIENCEMODE1 = 'sciencemode1'
SCIENCEMODE2 = 'sciencemode2'
PROTOCOLS: Tuple[str, ...] = (SCIENCEMODE1, SCIENCEMODE2)


@dataclass(frozen=True)
class DeviceLimits:
    """A device's absolute output limits."""

    max_pulse_width_us: float
    min_pulse_width_us: float   # smallest non-zero pulse width
    max_current_ma: float


DEVICE_LIMITS: Dict[str, DeviceLimits] = {
    # RehaStim 1: pulse width 0 or 10..500 us; current field 0..127 mA, but the device's
    # resolution is 2 mA and its maximum 126 mA.
    SCIENCEMODE1: DeviceLimits(max_pulse_width_us=500.0, min_pulse_width_us=10.0,
                               max_current_ma=126.0),
    # RehaStim 2: pulse width 0..500 us, current 0..130 mA.
    SCIENCEMODE2: DeviceLimits(max_pulse_width_us=500.0, min_pulse_width_us=0.0,
                               max_current_ma=130.0),
}
# The device's own watchdog: without a valid packet for this long it stops stimulating and
# resets (RehaStim 2, ScienceMode2 description); the RehaStim 1 has none.
DEVICE_WATCHDOG_S: Dict[str, Optional[float]] = {SCIENCEMODE1: None, SCIENCEMODE2: 1.2}
# The largest values any supported device accepts: the bound of a controller's parameters,
# which do not know the protocol (the stimulator clamps to its own device).
ANY_DEVICE_MAX_PULSE_WIDTH_US = max(d.max_pulse_width_us for d in DEVICE_LIMITS.values())
ANY_DEVICE_MAX_CURRENT_MA = max(d.max_current_ma for d in DEVICE_LIMITS.values())

# --- sensor boards (raw acquisition frames, docs/contracts.md) --------------------------------

SENSOR_BOARDS: Tuple[str, ...] = ('goniometer', 'insole', 'gyro', 'handle')
# The gyroscope board's segments, in its channel order (paper 002: gyroscopes at the pelvis,
# thighs, shanks and feet).
GYRO_SEGMENTS: Tuple[str, ...] = ('pelvis',) + tuple(
    f'{segment}_{side}' for side in SIDES for segment in ('thigh', 'shank', 'foot'))
