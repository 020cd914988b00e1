"""Batch API: trials with duck-typed controllers and envelopes, seeded variation, progress."""

import io
import math
from typing import List, Mapping, Tuple

from fes_plant_sim import batch
from fes_plant_sim.patient import load_named
import numpy as np
import pytest

QUAD_STANDING_US = 320.0   # paper 002 III.B: the quadriceps ON level


class RampDown:
    """Open-loop sit-down (paper 002 strategy 1): quadriceps from the ON level to 0 in T s."""

    def __init__(self, ramp_s: float) -> None:
        self.ramp_s = ramp_s
        self.name = f'ramp_{ramp_s}'
        self.seen: List[Tuple[float, float]] = []

    def reset(self) -> None:
        self.seen = []

    def step(self, t_s: float, angles: Mapping[str, float],
             velocities: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        self.seen.append((t_s, angles['knee_left']))
        level = QUAD_STANDING_US * max(0.0, 1.0 - t_s / self.ramp_s) if self.ramp_s > 0 else 0.0
        pw = np.array([level, 0, 0, 0, level, 0, 0, 0], float)
        return pw, np.full(8, 110.0)


class Cap:
    """A stand-in envelope that limits every channel's pulse width."""

    def __init__(self, limit_us: float) -> None:
        self.limit = limit_us
        self.commands = 0
        self.last = (np.zeros(8), np.zeros(8))

    def command(self, t_s: float, pw: np.ndarray, cur: np.ndarray) -> None:
        self.commands += 1
        self.last = (np.minimum(pw, self.limit), cur)

    def output(self, t_s: float) -> Tuple[np.ndarray, np.ndarray]:
        return self.last


@pytest.fixture(scope='module')
def p3():
    return load_named('p3_paper000')


def test_standing_holds_with_the_quadriceps_on(p3) -> None:
    trace = batch.run_trial(p3, RampDown(math.inf), 3.0)
    assert trace.angles['knee_left'][-1] < 0.2
    assert trace.seated_at_s is None
    assert len(trace.t) == 300 and trace.delivered_pw_us.shape == (300, 8)


class Unlock:
    """Stand 0.4 s, hamstrings at 260 us for 0.1 s (002: unlock the knees), then quadriceps."""

    name = 'unlock'

    def __init__(self, quadriceps_us: float) -> None:
        self.level = quadriceps_us

    def reset(self) -> None:
        pass

    def step(self, t_s: float, angles: Mapping[str, float],
             velocities: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        if t_s < 0.4:
            pw = [QUAD_STANDING_US, 0, 0, 0, QUAD_STANDING_US, 0, 0, 0]
        elif t_s < 0.5:
            pw = [0, 260.0, 0, 0, 0, 260.0, 0, 0]
        else:
            pw = [self.level, 0, 0, 0, self.level, 0, 0, 0]
        return np.array(pw, float), np.full(8, 110.0)


def test_unlocked_knees_fall_to_the_seat_unless_the_quadriceps_take_over(p3) -> None:
    fall = batch.run_trial(p3, Unlock(0.0), 4.0, stop_when_seated=True)
    assert fall.seated_at_s is not None
    assert fall.at_seat_contact('knee_left') > 0.5      # rad/s: an uncontrolled drop
    assert fall.angles['knee_left'].max() > math.radians(80)
    caught = batch.run_trial(p3, Unlock(QUAD_STANDING_US), 4.0)
    knee = caught.angles['knee_left']
    assert caught.seated_at_s is None
    before = knee[np.flatnonzero(caught.t < 0.4)[-1]]
    assert knee[(caught.t > 0.4) & (caught.t < 0.8)].max() > before + 0.02   # the unlock acts
    assert knee[-1] < math.radians(10)                                # and the knees re-lock
    # Stopped half a second after seating: the trace is shorter than the duration.
    assert fall.t[-1] < 3.0


def test_envelope_output_is_what_the_plant_gets(p3) -> None:
    cap = Cap(50.0)   # below every threshold: the patient sits down
    trace = batch.run_trial(p3, RampDown(math.inf), 4.0, envelope=cap)
    assert cap.commands == len(trace.t)
    assert np.all(trace.commanded_pw_us[:, 0] == QUAD_STANDING_US)
    assert np.all(trace.delivered_pw_us <= 50.0)
    assert trace.seated_at_s is not None


def test_controller_sees_noisy_quantised_angles_when_asked(p3) -> None:
    controller = RampDown(math.inf)
    trace = batch.run_trial(p3, controller, 0.5, sensor_noise=True, seed=4)
    seen = np.array([a for _, a in controller.seen])
    truth = trace.angles['knee_left']
    error = seen - truth
    assert np.all(np.abs(error) < np.radians(0.1) * 6 + 1e-4)
    assert np.std(error) > 0.0


def test_trials_are_reproducible_from_the_seed_and_vary_between_trials() -> None:
    make = lambda profile: RampDown(2.0)  # noqa: E731
    stream = io.StringIO()
    first = batch.run_trials(make, 3, seed=11, duration_s=0.3, progress=False)
    again = batch.run_trials(make, 3, seed=11, duration_s=0.3, progress=False)
    other = batch.run_trials(make, 3, seed=12, duration_s=0.3, progress=False)
    for a, b in zip(first, again):
        assert a.conditions == b.conditions
        assert np.array_equal(a.angles['knee_left'], b.angles['knee_left'])
    shares = [t.conditions.arm_share for t in first]
    assert len(set(shares)) == 3
    assert [t.conditions for t in other] != [t.conditions for t in first]
    bar = batch.Progress(3, 'x', stream)
    for done in range(1, 4):
        bar.update(done)
    assert '3/3' in stream.getvalue() and stream.getvalue().endswith('\n')


def test_sit_down_trials_cycle_over_the_paper_002_patients() -> None:
    traces = batch.sit_down_trials(lambda profile: RampDown(2.0), count=2, seed=1,
                                   progress=False)
    assert [t.profile for t in traces] == ['p1_paper002_female', 'p2_paper002_male']
    for trace in traces:
        assert trace.seated_at_s is not None
        assert trace.at_seat_contact('knee_right') > 0.0


def test_the_plant_node_draws_its_patient_as_trial_0_of_its_seed(p3) -> None:
    # The node calls draw_trial with the first child of its seed; a batch's trial 0 gets the
    # same child, whatever the number of trials.
    for seed in (0, 5):
        conditions, noise = batch.draw_trial(p3, np.random.SeedSequence(seed).spawn(1)[0])
        child = np.random.SeedSequence(seed).spawn(7)[0]
        assert batch.draw_trial(p3, child) == (conditions, noise)
        assert conditions != batch.draw_trial(p3, np.random.SeedSequence(seed).spawn(2)[1])[0]
    assert batch.draw_trial(p3, np.random.SeedSequence(1), vary=False)[0] is None
