"""
Batch trials without ROS: the plant, any controller and an optional safety envelope.

A controller is duck-typed (docs/contracts.md): ``reset()`` and
``step(t_s, angles_rad, velocities_rad_s) -> (pulse_width_us[8], current_ma[8])``; an envelope has
``command(t_s, pulse_width_us, current_ma)`` and ``output(t_s) -> (pulse_width_us, current_ma)``.
Per control period: the controller sees the joint angles and velocities (truth, or with the
goniometer's noise and quantisation when ``sensor_noise``), its command goes through the
envelope, and the plant integrates the period with what the envelope delivers.

``run_trials`` draws many trials from one seed: the patient (cycling over the given profiles),
the arm share and its left/right split, the arm reaction, the spasticity and each muscle's
strength; ``sit_down_trials`` is the paper 002 set-up (start standing with the controller's first
command already established in the muscles, stop once seated).
"""

from dataclasses import dataclass, field
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, TextIO, Tuple

from fes_common.contract import JOINT_NAMES, MUSCLES, SENSOR_BOARDS
from fes_plant_sim import sensors
from fes_plant_sim.patient import load_named, Profile
from fes_plant_sim.plant import Plant, PlantOptions, TrialConditions
import numpy as np

CONTROL_PERIOD_S = 0.01   # the goniometer's 100 Hz (docs/contracts.md)
# Seated = the seat carries at least this share of body weight and the knee has settled.
SEATED_WEIGHT_SHARE = 0.2
SEATED_KNEE_SPEED_RAD_S = 0.05


@dataclass
class Trace:
    """What one trial recorded, one row per control period (arrays over time)."""

    profile: str
    conditions: TrialConditions
    controller: str
    t: np.ndarray
    angles: Dict[str, np.ndarray]
    velocities: Dict[str, np.ndarray]
    commanded_pw_us: np.ndarray       # (N, 8)
    delivered_pw_us: np.ndarray       # (N, 8), after the envelope
    delivered_current_ma: np.ndarray  # (N, 8)
    hand_forces_n: np.ndarray         # (N, 6): left x, y, z, right x, y, z on the patient
    seat_force_n: np.ndarray          # (N, 2): x, z on the patient
    seat_side_n: np.ndarray           # (N, 2): the seat's vertical force under each thigh
    sole_normal_n: np.ndarray         # (N, 4): floor under heel, ball left, heel, ball right
    ground_horizontal_n: np.ndarray   # (N, 2): the floor's horizontal force per foot
    phase: List[Any] = field(default_factory=list)
    seated_at_s: Optional[float] = None
    wall_s: float = 0.0
    cpu_s: float = 0.0

    def seat_contact_index(self, threshold_n: float = 1.0,
                           off_seat_s: float = 0.2) -> Optional[int]:
        """Return the period the seat starts carrying weight after the body was off it."""
        loaded = self.seat_force_n[:, 1] > threshold_n
        off = 0
        for index, on in enumerate(loaded):
            if on and off * CONTROL_PERIOD_S >= off_seat_s:
                return index
            off = 0 if on else off + 1
        return None

    def at_seat_contact(self, name: str, threshold_n: float = 1.0) -> Optional[float]:
        """Return velocity ``name`` (rad/s) as the seat starts carrying weight."""
        index = self.seat_contact_index(threshold_n)
        return None if index is None else float(self.velocities[name][index])

    def peak_seat_force_n(self) -> float:
        """Return the largest vertical seat force of the trial (N)."""
        return float(np.max(self.seat_force_n[:, 1])) if len(self.t) else 0.0

    def real_time_factor(self, cpu: bool = False) -> float:
        """Return simulated seconds per wall (or this process's CPU) second of this trial."""
        spent = self.cpu_s if cpu else self.wall_s
        return float(self.t[-1] + CONTROL_PERIOD_S) / spent if spent > 0 else 0.0


def vary_conditions(profile: Profile, rng: np.random.Generator) -> TrialConditions:
    """
    Draw one trial's conditions.

    Arm share ~ N(share_mean, share_sd) clipped to [0, share_max] (paper 002: the hand support
    varies between trials); left share of it ~ N(0.5, 0.05) (002 saw left/right differences);
    arm reaction and spasticity scale ~ U(0.5, 1.5); each muscle's strength ~ N(1, 0.1) in
    [0.7, 1.3]. The spreads other than the arm share are chosen.
    """
    arm = profile.arm_effort
    return TrialConditions(
        arm_share=float(np.clip(rng.normal(arm.share_mean, arm.share_sd), 0.0, arm.share_max)),
        arm_left_fraction=float(np.clip(rng.normal(0.5, 0.05), 0.35, 0.65)),
        arm_reaction_scale=float(rng.uniform(0.5, 1.5)),
        spasticity_scale=float(rng.uniform(0.5, 1.5)),
        strength_scale=tuple(float(s) for s in np.clip(rng.normal(1.0, 0.1, len(MUSCLES)),
                                                       0.7, 1.3)))


def trial_seed(seed: int, index: int) -> np.random.SeedSequence:
    """Return trial ``index``'s child of a run's seed (``SeedSequence(seed).spawn(n)[index]``)."""
    return np.random.SeedSequence(seed, spawn_key=(index,))


def draw_trial(profile: Profile, child: np.random.SeedSequence,
               vary: bool = True) -> Tuple[Optional[TrialConditions], int]:
    """
    Return one trial's conditions (None: the profile's means) and its sensor-noise seed.

    ``child``: the trial's child of the run's seed (``trial_seed``); the plant node draws its
    patient as trial 0 of its seed.
    """
    rng = np.random.default_rng(child)
    conditions = vary_conditions(profile, rng) if vary else None
    return conditions, int(rng.integers(2 ** 31))


def run_trial(profile: Profile, controller: Any, duration_s: float, envelope: Any = None,
              posture: str = 'standing', conditions: Optional[TrialConditions] = None,
              sensor_noise: bool = False, seed: int = 0, stop_when_seated: bool = False,
              options: PlantOptions = PlantOptions()) -> Trace:
    """Run one trial and return its trace (see the module docstring)."""
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    plant = Plant(profile, options, conditions)
    plant.reset(posture)
    rng = np.random.default_rng(seed) if sensor_noise else None
    board = sensors.BOARDS[SENSOR_BOARDS[0]]   # the goniometer
    controller.reset()
    steps = int(round(duration_s / CONTROL_PERIOD_S))
    # Rows are appended as plain lists (cheaper per period) and stacked at the end.
    names = ('t', 'ang', 'vel', 'cmd', 'pw', 'cur', 'hands', 'seat', 'sides', 'soles',
             'ground')
    rows: Dict[str, list] = {name: [] for name in names}
    phases: List[Any] = []
    previous = None
    seated_at = None
    weight = profile.mass_kg * 9.81
    for k in range(steps):
        now = k * CONTROL_PERIOD_S
        angles, rates = plant.joint_states()
        if rng is not None:
            values = sensors.decode(board, sensors.encode(
                board, np.array([angles[j] for j in JOINT_NAMES]), rng))
            measured = dict(zip(JOINT_NAMES, values.tolist()))
            # Velocity as the controllers' sensor nodes derive it: difference of samples.
            seen = measured if previous is None else previous
            speeds = {j: (measured[j] - seen[j]) / CONTROL_PERIOD_S for j in JOINT_NAMES}
            previous = measured
        else:
            measured, speeds = angles, rates
        pw, cur = controller.step(now, measured, speeds)
        if envelope is not None:
            envelope.command(now, pw, cur)
            out_pw, out_cur = envelope.output(now)
        else:
            out_pw, out_cur = pw, cur
        plant.set_stimulation(out_pw, out_cur)
        if k == 0 and posture == 'standing':
            plant.muscles.settle()   # standing already, with this stimulation established
        rows['t'].append(now)
        rows['ang'].append([angles[j] for j in JOINT_NAMES])
        rows['vel'].append([rates[j] for j in JOINT_NAMES])
        rows['cmd'].append(list(pw))
        rows['pw'].append(list(out_pw))
        rows['cur'].append(list(out_cur))
        phases.append(getattr(controller, 'phase', None))
        plant.advance(CONTROL_PERIOD_S)
        # The forces at the period's start (the first stage of its integration).
        rows['hands'].append(plant.handle_forces())
        rows['seat'].append(plant.seat_force)
        rows['sides'].append(plant.seat_forces_per_side().tolist())
        rows['soles'].append(plant.forces.sole_normal.tolist())
        rows['ground'].append(plant.forces.sole_horizontal.tolist())
        if seated_at is None and plant.seat_force[1] > SEATED_WEIGHT_SHARE * weight and \
                abs(plant.v[1]) < SEATED_KNEE_SPEED_RAD_S:
            seated_at = plant.t
        if stop_when_seated and seated_at is not None and plant.t >= seated_at + 0.5:
            break
    arrays = {k: np.array(v, float) for k, v in rows.items()}
    return Trace(profile.name, plant.conditions, str(getattr(controller, 'name',
                                                             type(controller).__name__)),
                 arrays['t'], {j: arrays['ang'][:, i] for i, j in enumerate(JOINT_NAMES)},
                 {j: arrays['vel'][:, i] for i, j in enumerate(JOINT_NAMES)}, arrays['cmd'],
                 arrays['pw'], arrays['cur'], arrays['hands'], arrays['seat'], arrays['sides'],
                 arrays['soles'], arrays['ground'], phases, seated_at,
                 time.perf_counter() - start_wall, time.process_time() - start_cpu)


class Progress:
    """A plain-text progress bar on a stream (stderr by default)."""

    def __init__(self, total: int, label: str, stream: Optional[TextIO] = None) -> None:
        self.total = total
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()

    def update(self, done: int) -> None:
        """Draw the bar for ``done`` of ``total``."""
        width = 30
        filled = int(width * done / max(1, self.total))
        elapsed = time.perf_counter() - self.start
        self.stream.write(f'\r{self.label} [{"#" * filled}{"." * (width - filled)}] '
                          f'{done}/{self.total} {elapsed:.1f} s')
        if done >= self.total:
            self.stream.write('\n')
        self.stream.flush()


def run_trials(make_controller: Callable[[Profile], Any], count: int, seed: int,
               profiles: Sequence[str] = ('p3_paper000',), duration_s: float = 8.0,
               make_envelope: Optional[Callable[[Profile], Any]] = None,
               posture: str = 'standing', progress: bool = True, vary: bool = True,
               **trial_options: Any) -> List[Trace]:
    """
    Run ``count`` trials from ``seed``; trial i uses profile i mod len(profiles).

    ``make_controller(profile)`` (and ``make_envelope(profile)``) build a fresh object per
    trial. The i-th trial's conditions and noise come from the i-th child of the seed, so a
    trial does not depend on how many others ran before it.
    """
    loaded = [load_named(name) for name in profiles]
    bar = Progress(count, f'trials (seed {seed})') if progress else None
    traces = []
    for index in range(count):
        profile = loaded[index % len(loaded)]
        conditions, noise_seed = draw_trial(profile, trial_seed(seed, index), vary)
        envelope = make_envelope(profile) if make_envelope is not None else None
        traces.append(run_trial(profile, make_controller(profile), duration_s, envelope,
                                posture, conditions, seed=noise_seed, **trial_options))
        if bar is not None:
            bar.update(index + 1)
    return traces


def sit_down_trials(make_controller: Callable[[Profile], Any], count: int = 30, seed: int = 0,
                    profiles: Sequence[str] = ('p1_paper002_female', 'p2_paper002_male'),
                    **options: Any) -> List[Trace]:
    """Paper 002's experiment: trials from standing, ended half a second after seating."""
    options.setdefault('duration_s', 8.0)
    options.setdefault('stop_when_seated', True)
    return run_trials(make_controller, count, seed, profiles, posture='standing', **options)
