"""
The torque-velocity convention of every muscle, read from the plant's motion.

For each muscle (group and side) alone, from the seated posture: the change of its main joint's
velocity over a short advance with the muscle fully active, minus the change without it, is the
muscle's effect on the motion. Its sign at rest says which way the muscle moves the joint (its
action), found from the plant, not from the muscle module. Moving the joint that way (the muscle
shortens) must weaken the effect, moving it the other way (the muscle lengthens) must strengthen
it: Hill's concentric weakening and the eccentric gain, through the whole plant.
"""

from fes_common.contract import DEFAULT_CHANNEL_MUSCLES, MUSCLES
from fes_plant_sim import plant as pl
from fes_plant_sim.patient import load_named
import numpy as np
import pytest

# Everything but the muscles off, the body in the air (any joint velocity is then a motion
# the plant can have): gravity and inertia act alike with and without stimulation.
MUSCLES_ONLY = pl.PlantOptions(passive=False, damping=False, seat=False, arms=False,
                               spasticity=False, ground=False)
MAIN_JOINT = {'quadriceps': 'knee', 'hamstrings': 'knee', 'gluteal': 'hip'}
SPEED_RAD_S = 2.0     # about 115 deg/s, a sit-down knee speed
ADVANCE_S = 0.005


def _effect(profile, muscle: str, joint_velocity: float) -> float:
    """Return the muscle's effect on its main joint's velocity change over ADVANCE_S."""
    joint = f'{MAIN_JOINT[muscle.rsplit("_", 1)[0]]}_{muscle.rsplit("_", 1)[1]}'
    changes = []
    for stimulated in (True, False):
        plant = pl.Plant(profile, MUSCLES_ONLY)
        plant.reset('seated')
        v = np.zeros_like(plant.v)
        v[plant.joint_index(joint)] = joint_velocity
        plant.reset(q=plant.q, v=v)
        pw = np.zeros(8)
        if stimulated:
            pw[DEFAULT_CHANNEL_MUSCLES.index(muscle)] = 500.0   # above saturation
        plant.set_stimulation(pw, np.full(8, profile.reference_current_ma))
        plant.muscles.settle()
        plant.advance(ADVANCE_S)
        _, rates = plant.joint_states()
        changes.append(rates[joint] - joint_velocity)
    return changes[0] - changes[1]


@pytest.mark.parametrize('muscle', MUSCLES)
def test_a_shortening_muscle_is_weaker_and_a_lengthening_one_stronger(muscle) -> None:
    profile = load_named('p1_paper002_female')
    isometric = _effect(profile, muscle, 0.0)
    assert abs(isometric) > 1e-3, 'the muscle does not move its joint'
    action = np.sign(isometric)   # the way this muscle moves its joint, from the plant
    shortening = _effect(profile, muscle, action * SPEED_RAD_S) / isometric
    lengthening = _effect(profile, muscle, -action * SPEED_RAD_S) / isometric
    assert 0.0 <= shortening < 0.9, (muscle, shortening, lengthening)
    assert lengthening > 1.1, (muscle, shortening, lengthening)
