"""
Fill numba's on-disk cache of fes_plant_sim.stage, so no later process pays the compilation.

``python -m fes_plant_sim.compiled_cache`` runs every compiled path of the plant once (a short
trial of each posture with the muscles on, the outputs the nodes and the batch read, the
models' own accessors) and prints how many functions were compiled and how many loaded. A cold
cache costs tens of seconds of compilation in the first process that needs it; ``./fes setup``
runs this once after the stage's source changes, so test workers and nodes start warm.
"""

import sys
import time
from typing import Tuple

from fes_common.contract import NUM_CHANNELS
from fes_plant_sim import stage
from fes_plant_sim.patient import load_named
from fes_plant_sim.plant import Plant
import numba
import numpy as np

WARM_PROFILE = 'p1_paper002_female'


def dispatchers() -> list:
    """Return the compiled functions of fes_plant_sim.stage."""
    return [value for value in vars(stage).values()
            if isinstance(value, numba.core.registry.CPUDispatcher)]


def cache_counts() -> Tuple[int, int]:
    """Return (functions loaded from the cache, functions compiled) so far in this process."""
    hits = misses = 0
    for dispatcher in dispatchers():
        hits += sum(dispatcher.stats.cache_hits.values())
        misses += sum(dispatcher.stats.cache_misses.values())
    return hits, misses


def exercise() -> None:
    """Run every compiled path of the plant once."""
    plant = Plant(load_named(WARM_PROFILE))
    pattern = np.array([320.0, 0.0, 250.0, 0.0, 320.0, 0.0, 250.0, 0.0])
    for posture in ('standing', 'seated'):
        plant.reset(posture)
        plant.set_stimulation(pattern, np.full(NUM_CHANNELS, 110.0))
        plant.advance(0.05)
        plant.current_forces()
        plant.ground_reaction()
        plant.insole_forces()
        plant.points()
        plant.energy()
        plant.muscles.joint_torques(plant.q, plant.v)
        plant.muscles.damping(plant.q, plant.v)
        free = [np.zeros(plant.cushion.anchor_x.shape) for _ in range(4)]
        plant.cushion.forces(*free)
        plant.cushion.slide_anchors(*free)
        plant._tether(plant.q, plant.v, np.zeros(plant.nv))


def main() -> None:
    """Warm the cache and say what it cost."""
    start = time.perf_counter()
    exercise()
    hits, misses = cache_counts()
    print(f'fes_plant_sim.compiled_cache: {misses} compiled, {hits} loaded from the cache in '
          f'{time.perf_counter() - start:.1f} s')
    sys.exit(0)


if __name__ == '__main__':
    main()
