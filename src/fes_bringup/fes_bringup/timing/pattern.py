"""
The benchmark's sensor samples and the command each must produce, computed offline.

Plain Python. The controller runs in STANDING with the knee PID made a pure function of the
current knee angle (integral and derivative gains 0). The left knee follows a sawtooth of
``TEETH`` angles ``STEP_DEG`` apart, one tooth per sample, and the right knee one tooth
per left cycle, so the two quadriceps pulse widths differ for ``TEETH ** 2`` consecutive samples
(10 s at 100 Hz): far more than any latency. The expected pulse widths come from the same pure
controller class the node runs (``PhaseSwitch``), fed the angles the goniometer decodes from the
frames' counts.
"""

import math
from typing import Dict, List, Mapping, Sequence, Tuple

from fes_common.contract import JOINT_NAMES
from fes_control.controllers.factory import default_parameter_file, load_config
from fes_control.controllers.factory import read_parameter_files
from fes_control.controllers.phases import STANDING, STANDING_UP
from fes_control.controllers.switch import PhaseSwitch

TEETH = 32            # angles per knee
STEP_DEG = 1.0        # knee angle between teeth: kp * 1 deg = 4 us apart
LOW_DEG = -15.0       # lowest knee angle of the sawtooth (inside the goniometer's -20 deg)
KP_US_PER_DEG = 4.0   # 32 teeth: 170..294 us, inside the PID's 150..320 us clamp
# The wire carries whole microseconds (the driver truncates): a packet matches a sample within
# this, well under the 4 us between teeth.
MATCH_TOLERANCE_US = 1.5
JOINTS = JOINT_NAMES
QUADRICEPS = (0, 4)   # channel indices, left and right (docs/contracts.md channel map)

# docs/contracts.md, raw goniometer frames: 0..65535 over -pi..+pi rad.
GAIN_RAD_PER_COUNT = 2.0 * math.pi / 65535.0
OFFSET_RAD = -math.pi

# Controller parameters that make the PID a pure function of the angle.
CONTROLLER_OVERRIDES: Dict[str, object] = {
    'standing_strategy': 'pid',
    **{f'pid.{leg}.{name}': value for leg in ('left', 'right') for name, value in (
        ('ki_us_per_deg_s', 0.0), ('kd_us_s_per_deg', 0.0), ('kp_us_per_deg', KP_US_PER_DEG))},
}


def knee_deg(k: int) -> Tuple[float, float]:
    """Return the left and right knee angles of sample ``k``, deg."""
    return LOW_DEG + STEP_DEG * (k % TEETH), LOW_DEG + STEP_DEG * (k // TEETH % TEETH)


def counts_for(angles_rad: Sequence[float]) -> List[int]:
    """Return the 16-bit counts of the contract's default goniometer calibration."""
    return [int(round((a - OFFSET_RAD) / GAIN_RAD_PER_COUNT)) for a in angles_rad]


def angles_from(counts: Sequence[int]) -> List[float]:
    """Return the angles the goniometer decodes from ``counts`` (gain * counts + offset)."""
    return [GAIN_RAD_PER_COUNT * c + OFFSET_RAD for c in counts]


def sample_counts(k: int) -> List[int]:
    """Return the counts of frame ``k``: both knees on the sawtooth, hips and ankles at 0."""
    left, right = (math.radians(a) for a in knee_deg(k))
    return counts_for([0.0, left, 0.0, 0.0, right, 0.0])


def controller_parameters() -> Dict[str, object]:
    """Return the controller node's parameters for the benchmark (config file + overrides)."""
    values = read_parameter_files([default_parameter_file()])
    values.update(CONTROLLER_OVERRIDES)
    return values


def expected_pulse_widths(count: int, params: Mapping[str, object]) -> List[Tuple[float, float]]:
    """Return the quadriceps pulse widths the controller must command for samples 0..n-1."""
    switch = PhaseSwitch(load_config(params))
    switch.set_phase(STANDING_UP, STANDING_UP)
    switch.set_phase(STANDING, STANDING_UP)
    widths: List[Tuple[float, float]] = []
    for k in range(count):
        angles = dict(zip(JOINTS, angles_from(sample_counts(k))))
        velocities = dict.fromkeys(JOINTS, 0.0)
        pulse_width, _ = switch.step(0.01 * k, angles, velocities)
        widths.append(tuple(float(pulse_width[c]) for c in QUADRICEPS))
    return widths
