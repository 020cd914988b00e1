"""The compiled stage's cache: once warmed, a new process runs a trial without compiling."""

import subprocess
import sys

# A trial with a closed-loop-like controller and the outputs the plant node publishes, in a new
# process; it prints what that process compiled.
TRIAL = """
import numpy as np
from fes_plant_sim import batch, compiled_cache
from fes_plant_sim.patient import load_named
from fes_plant_sim.plant import Plant


class Ramp:
    name = 'ramp'

    def reset(self):
        pass

    def step(self, t, angles, velocities):
        level = 320.0 * max(0.0, 1.0 - t / 0.5)
        return np.array([level, 0, 0, 0, level, 0, 0, 0.0]), np.full(8, 110.0)


batch.run_trial(load_named('p2_paper002_male'), Ramp(), 1.0, posture='standing')
plant = Plant(load_named('p1_paper002_female'))
plant.advance(0.02)
plant.insole_forces(), plant.handle_forces(), plant.segment_rates(), plant.energy()
print('compiled', compiled_cache.cache_counts()[1])
"""


def test_a_warmed_cache_leaves_nothing_to_compile_in_a_new_process() -> None:
    subprocess.run([sys.executable, '-m', 'fes_plant_sim.compiled_cache'], check=True,
                   capture_output=True, timeout=600)
    result = subprocess.run([sys.executable, '-c', TRIAL], check=True, capture_output=True,
                            text=True, timeout=120)
    assert result.stdout.split()[-2:] == ['compiled', '0'], result.stdout + result.stderr
