"""
Muscle groups driven only by the delivered pulses: recruitment, activation, fatigue, torque.

Per muscle (quadriceps, hamstrings, gluteal per side), vectorised over the six:

* recruitment r in [0, 1] from the pulse charge: the pulse width scaled by current / reference
  current (equal charge recruits equally, the strength-duration relation's linear range), is 0 at
  or below the threshold pulse width, 1 at or above the saturation pulse width, and a smoothstep
  (3x^2 - 2x^3, monotonic) between, the sigmoid shape of FES recruitment curves;
* frequency factor: f^2 / (f^2 + f_half^2) normalised to 1 at the profile's reference frequency
  (tetanic fusion); a doublet or triplet counts as 1.5 or 2 times the frequency;
* activation: first order towards r * frequency factor, faster rising than falling;
* fatigue: the fitness model of Riener, Quintern and Schmidt (1996),
  df/dt = (f_min - f) a / T_fat + (1 - f)(1 - a) / T_rec;
* torque: T_max a f F_angle(theta) F_velocity(omega), F_angle a Gaussian about the group's
  optimal angle, F_velocity Hill's hyperbola (curvature 0.25) for shortening and a saturating
  branch 1.8 - 0.8 / (1 - 7.56 x / 0.25) rising to 1.8 (the asymptote of Thelen 2003) for
  lengthening (x = shortening velocity / v_max < 0).

The joint actions: quadriceps extend the knee; hamstrings flex the knee and extend the hip
(paper 002 II.C) with HAMSTRING_HIP_RATIO of their knee torque; gluteals extend the hip. Each
muscle acts on its own side's joints only. A muscle shortens while its main joint moves the way
the muscle moves it (the quadriceps while the knee extends), and lengthens the other way.
"""

from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

from fes_common.contract import JOINT_NAMES, MUSCLE_GROUPS, MUSCLES
from fes_plant_sim.patient import Muscle
import numpy as np

# The joint a group's torque-angle and torque-velocity factors read, and its actions (sign of
# the generalised torque on each joint it crosses, in the contract's joint conventions).
MAIN_JOINT = {'quadriceps': 'knee', 'hamstrings': 'knee', 'gluteal': 'hip'}
# Optimal joint angle per group (rad, contract conventions): knee extensor moment peaks near
# 60 deg of knee flexion, knee flexor moment near 30 deg, hip extensor moment in deep flexion
# (about 70 deg); chosen from the classical isometric joint moment-angle curves.
OPTIMAL_ANGLE_RAD = {'quadriceps': 1.05, 'hamstrings': 0.52, 'gluteal': 1.2}
# Hamstrings' hip extension moment as a share of their knee flexion moment (chosen: their hip
# and knee moment arms are of the same order, the hip one somewhat smaller).
HAMSTRING_HIP_RATIO = 0.6
HILL_CURVATURE = 0.25        # Hill 1938 a/F0
ECCENTRIC_ASYMPTOTE = 1.8    # Thelen 2003, maximal lengthening force over isometric
ECCENTRIC_SLOPE = 7.56       # shape factor of the lengthening branch (Thelen 2003's value)
CURVE = (HILL_CURVATURE, ECCENTRIC_ASYMPTOTE, ECCENTRIC_SLOPE)   # as the compiled code takes them

# The curves take one value or an array of them (numpy broadcasting).
Values = Union[float, np.ndarray]


def recruitment(pulse_width_us: Values, current_ma: Values, threshold_us: Values,
                saturation_us: Values, reference_current_ma: float) -> np.ndarray:
    """Return the recruited fraction in [0, 1] (zero at and below threshold, one at saturation)."""
    effective = np.asarray(pulse_width_us, float) * np.asarray(current_ma, float) / \
        reference_current_ma
    x = np.clip((effective - threshold_us) / (saturation_us - threshold_us), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def frequency_factor(frequency_hz: Values, pulses_per_period: Values,
                     half_hz: Values, reference_hz: Values) -> np.ndarray:
    """Return the force-frequency factor, 1 at the reference frequency, 0 without pulses."""
    per_period = np.asarray(pulses_per_period, float)
    effective = np.asarray(frequency_hz, float) * np.where(
        per_period > 1.0, 1.0 + 0.5 * (per_period - 1.0), 1.0)
    effective = np.where(per_period > 0.0, effective, 0.0)
    fused = effective ** 2 / (effective ** 2 + half_hz ** 2)
    return fused / (reference_hz ** 2 / (reference_hz ** 2 + half_hz ** 2))


def torque_angle(angle_rad: Values, optimal_rad: Values, width_rad: Values) -> np.ndarray:
    """Return the torque-angle factor, 1 at the optimal angle."""
    return np.exp(-((angle_rad - optimal_rad) / width_rad) ** 2)


def torque_velocity(shortening_rad_s: Values, max_velocity_rad_s: Values) -> np.ndarray:
    """Return the torque-velocity factor: 1 isometric, 0 at max shortening, to 1.8 lengthening."""
    x = np.asarray(shortening_rad_s, float) / max_velocity_rad_s
    k = HILL_CURVATURE
    # Each branch on its own side of zero (np.where evaluates both): the shortening curve's
    # pole at x = -k is never evaluated.
    xs = np.maximum(x, 0.0)
    shortening = np.clip((1.0 - xs) / (1.0 + xs / k), 0.0, None)
    xl = np.minimum(x, 0.0)
    lengthening = ECCENTRIC_ASYMPTOTE - (ECCENTRIC_ASYMPTOTE - 1.0) / (
        1.0 - ECCENTRIC_SLOPE * xl / k)
    return np.where(x >= 0.0, shortening, lengthening)


class MuscleSet:
    """The six muscle groups of one patient, with their activation and fatigue states."""

    def __init__(self, muscles: Mapping[str, Muscle], reference_current_ma: float,
                 strength_scale: Optional[Sequence[float]] = None,
                 joint_index: Optional[Mapping[str, int]] = None, dof: Optional[int] = None
                 ) -> None:
        """
        Build the set; ``joint_index`` maps contract joint names to generalised coordinates.

        By default the coordinates are the contract's JOINT_NAMES in order (six of them).
        """
        def column(key: str) -> np.ndarray:
            return np.array([getattr(muscles[name], key) for name in MUSCLES], float)

        if joint_index is None:
            joint_index = {name: i for i, name in enumerate(JOINT_NAMES)}
            dof = len(JOINT_NAMES)
        if dof is None:
            raise ValueError('MuscleSet: a joint_index needs the number of coordinates (dof)')
        self.names = MUSCLES
        self.reference_current_ma = reference_current_ma
        self.threshold = column('threshold_pw_us')
        self.saturation = column('saturation_pw_us')
        scale = np.ones(len(MUSCLES)) if strength_scale is None else np.asarray(strength_scale)
        self.max_torque = column('max_torque_nm') * scale
        self.tau_act = column('activation_time_s')
        self.tau_deact = column('deactivation_time_s')
        self.fatigue_time = column('fatigue_time_s')
        self.recovery_time = column('recovery_time_s')
        self.min_fitness = column('min_fitness')
        self.max_velocity = column('max_velocity_rad_s')
        self.width = column('angle_width_rad')
        self.half_hz = column('frequency_half_hz')
        self.reference_hz = column('reference_frequency_hz')
        groups = [name.rsplit('_', 1)[0] for name in MUSCLES]
        sides = [name.rsplit('_', 1)[1] for name in MUSCLES]
        assert set(groups) == set(MUSCLE_GROUPS)
        self.optimal = np.array([OPTIMAL_ANGLE_RAD[g] for g in groups])
        # The coordinate each muscle's factors read, and the action matrix (dof x 6).
        self.angle_index = np.array([joint_index[f'{MAIN_JOINT[g]}_{s}']
                                     for g, s in zip(groups, sides)])
        self.action = np.zeros((dof, len(MUSCLES)))
        for i, (g, side) in enumerate(zip(groups, sides)):
            knee, hip = joint_index[f'knee_{side}'], joint_index[f'hip_{side}']
            if g == 'quadriceps':
                self.action[knee, i] = -1.0
            elif g == 'hamstrings':
                self.action[knee, i] = 1.0
                self.action[hip, i] = -HAMSTRING_HIP_RATIO
            else:
                self.action[hip, i] = -1.0
        # Shortening velocity = (sign of the main action) * joint velocity: a muscle shortens
        # while its joint moves the way the muscle moves it (quadriceps: knee extending).
        self.main_sign = self.action[self.angle_index, np.arange(len(MUSCLES))]
        # activation * fitness * max torque, cached until they change
        self._strength: Optional[np.ndarray] = None
        self.activation = np.zeros(len(MUSCLES))
        self.fitness = np.ones(len(MUSCLES))
        self.drive = np.zeros(len(MUSCLES))
        self._gain_dt = -1.0
        self._stim_pack: Optional[List[Tuple[float, float, float, float]]] = None
        self._x_scale = self.main_sign / self.max_velocity
        self._inv_width = 1.0 / self.width
        self.angle_index = self.angle_index.astype(np.int64)
        self._table: Optional[np.ndarray] = None
        # Imported here: the controllers use this module's curves without the compiled code.
        from fes_plant_sim import stage
        self._stage = stage

    @property
    def activation(self) -> np.ndarray:
        """Return the activation per muscle (assign a new array to change it)."""
        return self._activation

    @activation.setter
    def activation(self, value: np.ndarray) -> None:
        self._activation = np.array(value, float)
        self._strength = self._table = None

    @property
    def fitness(self) -> np.ndarray:
        """Return the fatigue fitness per muscle (assign a new array to change it)."""
        return self._fitness

    @fitness.setter
    def fitness(self, value: np.ndarray) -> None:
        self._fitness = np.array(value, float)
        self._strength = self._table = None

    def rest(self) -> None:
        """Relax and rest every muscle (start of a trial)."""
        self.activation = np.zeros(len(MUSCLES))
        self.fitness = np.ones(len(MUSCLES))
        self.drive = np.zeros(len(MUSCLES))

    def set_stimulation(self, pulse_width_us: Sequence[float], current_ma: Sequence[float],
                        frequency_hz: Sequence[float], pulses_per_period: Sequence[float]
                        ) -> None:
        """Set the delivered pulses per muscle (sequences in MUSCLES order)."""
        # The formulas of recruitment() and frequency_factor(), per muscle in plain floats
        # (once per control period; tested equal to the vectorised functions).
        if self._stim_pack is None:
            self._stim_pack = list(zip(self.threshold.tolist(), self.saturation.tolist(),
                                       self.half_hz.tolist(), self.reference_hz.tolist()))
        drive = []
        for pw, cur, freq, per, (low, high, half, ref) in zip(
                pulse_width_us, current_ma, frequency_hz, pulses_per_period, self._stim_pack):
            x = (pw * cur / self.reference_current_ma - low) / (high - low)
            x = 0.0 if not x > 0.0 else (1.0 if x > 1.0 else x)
            if per <= 0.0 or x == 0.0:
                drive.append(0.0)
                continue
            f = freq * (1.0 + 0.5 * (per - 1.0) if per > 1.0 else 1.0)
            fused = f * f / (f * f + half * half) / (ref * ref / (ref * ref + half * half))
            drive.append(x * x * (3.0 - 2.0 * x) * fused)
        self.drive = np.array(drive)

    def settle(self) -> None:
        """Put activation at its steady state for the present drive (start of a trial)."""
        self.activation = self.drive.copy()

    def update(self, dt_s: float) -> None:
        """Advance activation (exact first-order step) and fatigue by ``dt_s``."""
        if dt_s != self._gain_dt:
            self._gain_dt = dt_s
            self._gain_up = (1.0 - np.exp(-dt_s / self.tau_act)).tolist()
            self._gain_down = (1.0 - np.exp(-dt_s / self.tau_deact)).tolist()
            self._fatigue_rate = (dt_s / self.fatigue_time).tolist()
            self._recovery_rate = (dt_s / self.recovery_time).tolist()
            self._fmin = self.min_fitness.tolist()
        # Six muscles: plain floats are faster than numpy for this size (once per period).
        drive, act, fit = self.drive.tolist(), self.activation.tolist(), self.fitness.tolist()
        for i in range(len(act)):
            act[i] += (drive[i] - act[i]) * (self._gain_up[i] if drive[i] > act[i]
                                             else self._gain_down[i])
            a = min(1.0, max(0.0, act[i]))
            f = fit[i] + (self._fmin[i] - fit[i]) * a * self._fatigue_rate[i] + \
                (1.0 - fit[i]) * (1.0 - a) * self._recovery_rate[i]
            fit[i] = min(1.0, max(self._fmin[i], f))
        self.activation = act
        self.fitness = fit

    def strength(self) -> np.ndarray:
        """Return activation * fitness * maximal torque per muscle (N m)."""
        strength = self._strength
        if strength is None:
            strength = self._strength = self.activation * self.fitness * self.max_torque
        return strength

    def muscle_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return each muscle's torque about its main joint (N m, >= 0)."""
        angle = q[self.angle_index]
        shortening = self.main_sign * v[self.angle_index]
        return self.strength() * torque_angle(angle, self.optimal, self.width) * \
            torque_velocity(shortening, self.max_velocity)

    def torque_table(self) -> np.ndarray:
        """
        Return the per-muscle rows the compiled torque reads (fes_plant_sim.stage).

        Rows: shortening velocity per joint velocity (action sign / maximal velocity), optimal
        angle, 1 / angle width, strength (activation * fitness * maximal torque).
        """
        table = self._table
        if table is None or self._strength is None:
            table = self._table = np.array([self._x_scale, self.optimal, self._inv_width,
                                            self.strength()])
        return table

    def joint_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return the generalised torques of all muscles, summed (the compiled formula)."""
        tau = np.zeros(self.action.shape[0])
        self._stage.muscle_torques(np.asarray(q, float), np.asarray(v, float),
                                   self.angle_index,
                                   self.torque_table(), self.action, *CURVE, tau)
        return tau

    def damping(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """
        Return -d(torque)/d(velocity) of each muscle about its main joint (N m s/rad, >= 0).

        The slope of the torque-velocity factor at the present velocity: the muscle's viscous
        stiffness, which sets how short an integration step must be.
        """
        damping = np.zeros(len(MUSCLES))
        self._stage.muscle_damping(np.asarray(q, float), np.asarray(v, float),
                                   self.angle_index, self.torque_table(), *CURVE, damping)
        return damping

    def summary(self) -> Dict[str, float]:
        """Return activation and fitness per muscle name."""
        return {**{f'{n}.activation': float(a) for n, a in zip(self.names, self.activation)},
                **{f'{n}.fitness': float(f) for n, f in zip(self.names, self.fitness)}}
