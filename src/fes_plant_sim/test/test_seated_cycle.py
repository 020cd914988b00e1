"""A sit-stand-sit cycle ends in the seated posture it started from."""

import math
from typing import Dict, Mapping, Tuple

from fes_common.contract import JOINT_NAMES
from fes_plant_sim.patient import load_named
from fes_plant_sim.plant import Plant, TrialConditions
import numpy as np
import pytest

QUAD_ON_US, GLUTEAL_US = 320.0, 250.0    # paper 002 III.B
RISE_AT_S, RAMP_S = 1.0, 2.0             # stand-up ramp (002 II.D; config: 2 s)
LOWER_AT_S = 7.0                         # the open-loop sit-down ramp starts here (002 /1/)
END_S = 18.0
PERIOD_S = 0.01
SETTLED_S = 0.9                          # the seated posture before the stand-up
STANDING_S = (5.0, 6.5)
ANGLE_TOLERANCE_DEG = 3.0                # every leg joint, each side
PLACE_TOLERANCE_M = 0.02                 # the hips on the seat, the heels on the floor


class Cycle:
    """Open-loop stand-up ramp, standing on the ON levels, open-loop sit-down ramp."""

    name = 'open_loop_cycle'

    def reset(self) -> None:
        """Nothing to reset."""

    def step(self, t_s: float, angles: Mapping[str, float],
             velocities: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        """Return the cycle's pattern at ``t_s``."""
        rise = min(1.0, max(0.0, (t_s - RISE_AT_S) / RAMP_S))
        lower = min(1.0, max(0.0, (t_s - LOWER_AT_S) / RAMP_S))
        level = rise * (1.0 - lower)
        pw = np.array([QUAD_ON_US * level, 0, GLUTEAL_US * level, 0] * 2, float)
        return pw, np.full(8, 110.0)


def _posture(plant: Plant) -> Dict[str, float]:
    """Return the leg joint angles (deg) and the hips' and heels' places (m)."""
    angles, _ = plant.joint_states()
    points = plant.points()
    return {**{joint: math.degrees(angles[joint]) for joint in JOINT_NAMES},
            'hip_x': points['pelvis'][0], 'heel_left_x': points['heel_left'][0],
            'heel_right_x': points['heel_right'][0]}


@pytest.mark.parametrize('name', ['p1_paper002_female', 'p2_paper002_male'])
def test_the_seated_posture_after_a_cycle_equals_the_one_before(name: str) -> None:
    profile = load_named(name)
    plant = Plant(profile, conditions=TrialConditions.nominal(profile))
    plant.reset('seated')
    cycle = Cycle()
    before, knees_standing, seat_standing = None, [], []
    for k in range(int(round(END_S / PERIOD_S))):
        t = k * PERIOD_S
        angles, rates = plant.joint_states()
        plant.set_stimulation(*cycle.step(t, angles, rates))
        plant.advance(PERIOD_S)
        if k == int(round(SETTLED_S / PERIOD_S)):
            before = _posture(plant)
        if STANDING_S[0] <= plant.t <= STANDING_S[1]:
            knees_standing.append(max(abs(angles['knee_left']), abs(angles['knee_right'])))
            seat_standing.append(plant.seat_force[1])
    after = _posture(plant)
    # It stood up in between: knees nearly straight, the seat free.
    assert math.degrees(max(knees_standing)) < 15.0
    assert max(seat_standing) < 1.0
    assert plant.seat_force[1] > 0.3 * profile.mass_kg * 9.81   # and sits again
    for joint in JOINT_NAMES:
        assert abs(after[joint] - before[joint]) < ANGLE_TOLERANCE_DEG, (joint, before, after)
    for place in ('hip_x', 'heel_left_x', 'heel_right_x'):
        assert abs(after[place] - before[place]) < PLACE_TOLERANCE_M, (place, before, after)
