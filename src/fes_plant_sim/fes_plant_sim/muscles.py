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
(paper 002 II.C) with HAMSTRING_HIP_RATIO of their knee torque; gluteals extend the hip.
"""

import math
from typing import Dict, Mapping, Sequence

from fes_plant_sim.patient import GROUPS, Muscle, MUSCLES
import numpy as np

KNEE, HIP = 1, 2  # joint indices of body.JOINTS (ankle, knee, hip, neck)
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


def recruitment(pulse_width_us: np.ndarray, current_ma: np.ndarray, threshold_us: np.ndarray,
                saturation_us: np.ndarray, reference_current_ma: float) -> np.ndarray:
    """Return the recruited fraction in [0, 1] (zero at and below threshold, one at saturation)."""
    effective = np.asarray(pulse_width_us, float) * np.asarray(current_ma, float) / \
        reference_current_ma
    x = np.clip((effective - threshold_us) / (saturation_us - threshold_us), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def frequency_factor(frequency_hz: np.ndarray, pulses_per_period: np.ndarray,
                     half_hz: np.ndarray, reference_hz: np.ndarray) -> np.ndarray:
    """Return the force-frequency factor, 1 at the reference frequency, 0 without pulses."""
    per_period = np.asarray(pulses_per_period, float)
    effective = np.asarray(frequency_hz, float) * np.where(
        per_period > 1.0, 1.0 + 0.5 * (per_period - 1.0), 1.0)
    effective = np.where(per_period > 0.0, effective, 0.0)
    fused = effective ** 2 / (effective ** 2 + half_hz ** 2)
    return fused / (reference_hz ** 2 / (reference_hz ** 2 + half_hz ** 2))


def torque_angle(angle_rad: np.ndarray, optimal_rad: np.ndarray,
                 width_rad: np.ndarray) -> np.ndarray:
    """Return the torque-angle factor, 1 at the optimal angle."""
    return np.exp(-((angle_rad - optimal_rad) / width_rad) ** 2)


def torque_velocity(shortening_rad_s: np.ndarray, max_velocity_rad_s: np.ndarray) -> np.ndarray:
    """Return the torque-velocity factor: 1 isometric, 0 at max shortening, to 1.8 lengthening."""
    x = np.asarray(shortening_rad_s, float) / max_velocity_rad_s
    k = HILL_CURVATURE
    shortening = np.clip((1.0 - x) / (1.0 + x / k), 0.0, None)
    xl = np.minimum(x, 0.0)
    lengthening = ECCENTRIC_ASYMPTOTE - (ECCENTRIC_ASYMPTOTE - 1.0) / (
        1.0 - ECCENTRIC_SLOPE * xl / k)
    return np.where(x >= 0.0, shortening, lengthening)


class MuscleSet:
    """The six muscle groups of one patient, with their activation and fatigue states."""

    def __init__(self, muscles: Mapping[str, Muscle], reference_current_ma: float,
                 strength_scale: Sequence[float] = None) -> None:
        def column(key: str) -> np.ndarray:
            return np.array([getattr(muscles[name], key) for name in MUSCLES], float)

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
        self.optimal = np.array([OPTIMAL_ANGLE_RAD[g] for g in groups])
        # Angle each group's torque-angle factor reads, and its joint action matrix (4 x 6).
        self.angle_joint = np.array([KNEE if g != 'gluteal' else HIP for g in groups])
        self.action = np.zeros((4, len(MUSCLES)))
        for i, g in enumerate(groups):
            if g == 'quadriceps':
                self.action[KNEE, i] = -1.0
            elif g == 'hamstrings':
                self.action[KNEE, i] = 1.0
                self.action[HIP, i] = -HAMSTRING_HIP_RATIO
            else:
                self.action[HIP, i] = -1.0
        # Shortening velocity = (sign of the main action) * joint velocity: a muscle shortens
        # while its joint moves the way the muscle moves it (quadriceps: knee extending).
        self.main_sign = np.array([self.action[j, i] for i, j in enumerate(self.angle_joint)])
        self._strength = None   # activation * fitness * max torque, cached until they change
        self.activation = np.zeros(len(MUSCLES))
        self.fitness = np.ones(len(MUSCLES))
        self.drive = np.zeros(len(MUSCLES))
        self._gain_dt = -1.0
        self._pack = None
        self._stim_pack = None
        assert set(groups) == set(GROUPS)

    @property
    def activation(self) -> np.ndarray:
        """Return the activation per muscle (assign a new array to change it)."""
        return self._activation

    @activation.setter
    def activation(self, value: np.ndarray) -> None:
        self._activation = np.array(value, float)
        self._strength = None

    @property
    def fitness(self) -> np.ndarray:
        """Return the fatigue fitness per muscle (assign a new array to change it)."""
        return self._fitness

    @fitness.setter
    def fitness(self, value: np.ndarray) -> None:
        self._fitness = np.array(value, float)
        self._strength = None

    def rest(self) -> None:
        """Relax and rest every muscle (start of a trial)."""
        self.activation = np.zeros(len(MUSCLES))
        self.fitness = np.ones(len(MUSCLES))
        self.drive = np.zeros(len(MUSCLES))

    def set_stimulation(self, pulse_width_us: np.ndarray, current_ma: np.ndarray,
                        frequency_hz: np.ndarray, pulses_per_period: np.ndarray) -> None:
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
        # Six muscles: plain floats are faster than numpy for this size (hot path).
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

    def muscle_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return each muscle's torque about its main joint (N m, >= 0)."""
        angle = q[self.angle_joint]
        shortening = self.main_sign * v[self.angle_joint]
        return self.max_torque * self.activation * self.fitness * \
            torque_angle(angle, self.optimal, self.width) * \
            torque_velocity(shortening, self.max_velocity)

    def joint_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return the generalised torques (ankle, knee, hip, neck) of all muscles, summed."""
        return np.array(self.joint_torques_list(np.asarray(q).tolist(), np.asarray(v).tolist()))

    def joint_torques_list(self, ql: Sequence[float], vl: Sequence[float]) -> list:
        """Return joint_torques for plain-float q, v (the same maths, for the hot path)."""
        if self._strength is None:
            self._strength = (self.activation * self.fitness * self.max_torque).tolist()
            self._any = any(s > 0.0 for s in self._strength)
        tau = [0.0, 0.0, 0.0, 0.0]
        if not self._any:
            return tau
        if self._pack is None:
            sparse = [[(j, c) for j, c in enumerate(column) if c != 0.0]
                      for column in self.action.T.tolist()]
            self._pack = list(zip(self.angle_joint.tolist(), self.main_sign.tolist(),
                                  self.optimal.tolist(), self.width.tolist(),
                                  self.max_velocity.tolist(), sparse))
        k = HILL_CURVATURE
        for t_max_a, pack in zip(self._strength, self._pack):
            joint, sign, optimal, width, v_max, action = pack
            if t_max_a <= 0.0:
                continue
            x = sign * vl[joint] / v_max
            if x >= 0.0:
                fv = max(0.0, (1.0 - x) / (1.0 + x / k))
            else:
                fv = ECCENTRIC_ASYMPTOTE - (ECCENTRIC_ASYMPTOTE - 1.0) / (
                    1.0 - ECCENTRIC_SLOPE * x / k)
            torque = t_max_a * math.exp(-((ql[joint] - optimal) / width) ** 2) * fv
            for j, coefficient in action:
                tau[j] += coefficient * torque
        return tau

    def summary(self) -> Dict[str, float]:
        """Return activation and fitness per muscle name."""
        return {**{f'{n}.activation': float(a) for n, a in zip(self.names, self.activation)},
                **{f'{n}.fitness': float(f) for n, f in zip(self.names, self.fitness)}}
