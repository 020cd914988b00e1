"""
The sit-stand-sit plant: the Pinocchio model of a profile with contacts, arms and muscles.

State: q, v of the four joints (ankle, knee, hip, neck; body.JOINTS). Each call of
``advance(duration)`` holds the delivered stimulation; per control period (CONTROL_CHUNK_S) it
updates the slow states (muscle activation and fatigue, spasticity, the voluntary arm effort)
and then integrates with Pinocchio's articulated-body algorithm and classical RK4: a 5 ms step
while the seat or a deep range end acts, 10 ms otherwise. Muscle torques, seat, taut arms and
passive moments are evaluated at every RK4 stage.

Forces and why they are where they are:

* feet: fixed to the ground (the foot link is the fixed base). The ground reaction and its
  centre of pressure are computed from the ankle's joint reaction (``ground_reaction``); a
  negative vertical reaction (the ground would have to pull) is counted, not prevented.
* seat: a horizontal cushion at ``seat_height_m`` behind ``seat_front_m``, a spring-damper
  (force >= 0) with regularised Coulomb friction at two points under the thigh (ischium under
  the hip, and mid-thigh), SEAT_TISSUE_M below the thigh axis.
* arms: paper 000's second branch as a one-sided constraint (straight arms never let the
  shoulder leave the handle by more than upper arm + forearm); and the voluntary effort: the
  hands push the shoulders up by a share of body weight (ArmEffort) that rises with knee
  flexion velocity, and hold the shoulders over a reference (horizontal spring-damper) and the
  trunk upright (a moment through the shoulder girdle), all bounded and faded out when the
  shoulder is at the arms' reach of the handles.
* muscles: fes_plant_sim.muscles; knee flexor spasticity: a velocity-dependent flexion torque.
* passive joint moments: double exponential at both ends of the range plus viscous damping;
  the neck has a voluntary spring-damper (neck muscles are not paralysed).
"""

from dataclasses import dataclass, field
import math
from typing import Dict, Optional, Sequence, Tuple

from fes_plant_sim.body import AXIS_SIGN, Body, build_body, HEEL_BEHIND_ANKLE_FRACTION, to_urdf
from fes_plant_sim.muscles import MuscleSet
from fes_plant_sim.patient import MUSCLES, Profile
import numpy as np
import pinocchio as pin

GRAVITY = 9.81
CONTROL_CHUNK_S = 0.01          # slow forces are held at most this long (one control period)
SEAT_TISSUE_M = 0.07            # chosen: soft tissue and bone between thigh axis and seat
SEAT_POINTS = (0.5, 1.0)        # contact points at these fractions of the thigh from the knee
SEAT_FRICTION = 1.0             # chosen: clothing on an upholstered cushion
# Regularisation of Coulomb friction; keeps RK4 well inside its stability bound at 5 ms
# (mu N / v_eps * h / m < 1 for the seated body).
FRICTION_VELOCITY_M_S = 0.05
ARM_REACH_MARGIN_M = 0.05       # voluntary arm force fades over this margin at full reach
# Straight arms on the handles: paper 000's second branch (handle - forearm - upper arm -
# shoulder) as a one-sided distance constraint, stiff spring-damper when the arms are taut.
ARM_TETHER_STIFFNESS_N_M = 20000.0   # chosen: both straight arms and the shoulder girdle
ARM_TETHER_DAMPING_N_S_M = 800.0     # chosen: near-critical for the body on the arms
SEATED_TRUNK_LEAN_RAD = 0.15    # chosen: the seated trunk leans about 9 deg forward
STANDING_TRUNK_LEAN_RAD = 0.03  # chosen: reference trunk lean of the arms when standing
# The fine step is used when a range end is this deep (e^2: ~7 times its end moment) or a
# seat contact point is within the margin of the cushion (a coarse step moves about 1 cm).
# Seat and taut-arm springs alone are soft enough for the coarse step (omega h < 0.4); the
# seat's regularised friction is not.
STIFF_STOP_X = 2.0
STIFF_MARGIN_M = 0.03
STOP_DAMPING_S_RAD = 1.5        # chosen: Hunt-Crossley factor of the range-end moments
EXP_FLOOR = -14.0               # e^-14 (< 1e-6): moment negligible, skipped with its energy
EXP_KNEE = 4.0                  # passive moments grow linearly past e^4 (bounded stiffness)
FOOT_COM_FRACTION = 0.25        # foot COM in front of the ankle axis, share of foot length
# Insole cell positions along the foot from the heel, m (docs/contracts.md).
HEEL_CELL_M, FORE_CELL_M = 0.02, 0.165

DEFAULT_CHANNEL_MUSCLES = ('quadriceps_left', 'hamstrings_left', 'gluteal_left', 'none',
                           'quadriceps_right', 'hamstrings_right', 'gluteal_right', 'none')
JOINT_NAMES = ('hip_left', 'knee_left', 'ankle_left', 'hip_right', 'knee_right', 'ankle_right')


@dataclass(frozen=True)
class PlantOptions:
    """Switches for the physics checks, and the integration step."""

    muscles: bool = True
    passive: bool = True       # elastic joint moments and the neck spring (conservative)
    damping: bool = True       # joint and neck viscous damping
    seat: bool = True
    arms: bool = True
    spasticity: bool = True
    integrator: str = 'rk4'    # 'rk4' or 'euler' (semi-implicit)
    dt_s: float = 0.005        # step while a stiff element is engaged (seat, deep range end)
    free_dt_s: float = 0.01    # step otherwise (RK4 is accurate there at 10 ms)


@dataclass(frozen=True)
class TrialConditions:
    """What varies between trials of one patient (batch draws these from a seed)."""

    arm_share: float = 0.3               # the share of body weight the arms carry at rest
    arm_left_fraction: float = 0.5       # share of the arm force on the left handle
    arm_reaction_scale: float = 1.0      # scales the arm reaction to knee flexion velocity
    spasticity_scale: float = 1.0        # scales the profile's spasticity gain
    strength_scale: Tuple[float, ...] = field(default=(1.0,) * len(MUSCLES))

    @staticmethod
    def nominal(profile: Profile) -> 'TrialConditions':
        """Return the profile's mean conditions."""
        return TrialConditions(arm_share=profile.arm_effort.share_mean)


def _u(phi: float) -> Tuple[float, float]:
    return math.sin(phi), math.cos(phi)


def _exp_linear(x: float) -> float:
    """Return e^x, continued linearly past x = EXP_KNEE so the stiffness stays bounded."""
    if x <= EXP_KNEE:
        return math.exp(x)
    return math.exp(EXP_KNEE) * (1.0 + x - EXP_KNEE)


def _exp_linear_integral(x: float) -> float:
    """Return the integral of _exp_linear from -infinity to x (its potential energy)."""
    if x <= EXP_KNEE:
        return math.exp(x)
    d = x - EXP_KNEE
    return math.exp(EXP_KNEE) * (1.0 + d + 0.5 * d * d)


class Plant:
    """One patient in the sit-stand-sit task, integrated without ROS."""

    def __init__(self, profile: Profile, options: PlantOptions = PlantOptions(),
                 conditions: Optional[TrialConditions] = None,
                 channel_muscles: Sequence[str] = DEFAULT_CHANNEL_MUSCLES) -> None:
        if len(channel_muscles) != 8:
            raise ValueError(f'channel_muscles needs 8 entries, got {len(channel_muscles)}')
        for name in channel_muscles:
            if name != 'none' and name not in MUSCLES:
                raise ValueError(f'channel_muscles: unknown muscle {name!r}; expected one of '
                                 f'{list(MUSCLES)} or none')
        self.profile = profile
        self.options = options
        self.conditions = conditions or TrialConditions.nominal(profile)
        self.body: Body = build_body(profile)
        self.urdf = to_urdf(self.body, profile.name)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        self.channel_index = [MUSCLES.index(n) if n != 'none' else -1 for n in channel_muscles]
        self.muscles = MuscleSet(profile.muscles, profile.reference_current_ma,
                                 self.conditions.strength_scale)
        self._default_hz = float(self.muscles.reference_hz[0])
        self._lengths = [link.length_m for link in self.body.links]
        env = profile.environment
        seg = profile.segments
        self.handle = (env.handle_forward_m, env.handle_height_m)
        self._seat_pack = (env.seat_height_m, env.seat_front_m, env.seat_stiffness_n_m,
                           env.seat_damping_n_s_m)
        self.reach_m = seg.upper_arm_m + seg.forearm_m
        self.seated_hip_z = env.seat_height_m + SEAT_TISSUE_M
        self.standing_hip_z = seg.ankle_height_m + seg.shank_m + seg.thigh_m
        self.seated_shoulder_x = -seg.thigh_m + seg.trunk_m * math.sin(SEATED_TRUNK_LEAN_RAD)
        damp = 1.0 if options.damping else 0.0
        self._passive_pack = tuple(
            (p.low_rad, p.high_rad, p.k_low_nm, p.k_high_nm, p.slope_per_rad,
             damp * p.damping_nm_s_rad)
            for p in (profile.passive[j] for j in ('ankle', 'knee', 'hip')))
        self._neck_k = profile.neck_stiffness_nm_rad
        self._stop_damping = damp * STOP_DAMPING_S_RAD
        self._neck_d = damp * profile.neck_damping_nm_s_rad
        hamstrings = [profile.muscles[f'hamstrings_{s}'].max_torque_nm for s in ('left', 'right')]
        self._spastic = [profile.spasticity[side] for side in ('left', 'right')]
        self._spastic_max = [h * sp.gain * self.conditions.spasticity_scale
                             for h, sp in zip(hamstrings, self._spastic)]
        self.reset('seated')

    # ----------------------------------------------------------------- state and postures
    def seated_posture(self) -> np.ndarray:
        """Return q seated: shank vertical, thigh horizontal, trunk leaning slightly forward."""
        return np.array([0.0, 0.5 * math.pi, 0.5 * math.pi + SEATED_TRUNK_LEAN_RAD, 0.0])

    def standing_posture(self) -> np.ndarray:
        """Return q standing: knees and hips nearly straight, trunk upright."""
        return np.array([0.02, 0.03, 0.01 + STANDING_TRUNK_LEAN_RAD, 0.0])

    def reset(self, posture: str = 'seated', q: Optional[Sequence[float]] = None,
              v: Optional[Sequence[float]] = None) -> None:
        """Reset time, state, muscles (rested, relaxed), spasticity and arm effort."""
        if q is None:
            if posture not in ('seated', 'standing'):
                raise ValueError(f"posture must be 'seated' or 'standing', got {posture!r}")
            q = self.seated_posture() if posture == 'seated' else self.standing_posture()
        self.q = np.array(q, float)
        self.v = np.zeros(4) if v is None else np.array(v, float)
        self.t = 0.0
        self.muscles.rest()
        self.spasm = [0.0, 0.0]
        self.arm_share = self.conditions.arm_share
        self.seat_force = (0.0, 0.0)
        self.arm_force = (0.0, 0.0)
        self.tether_force = (0.0, 0.0)
        self.arm_moment = 0.0
        self._slow_total = [0.0, 0.0, 0.0, 0.0]
        self.ground_tension_count = 0
        self.delivered = (np.zeros(8), np.zeros(8))
        self._last_stimulation = None

    # ------------------------------------------------------------------------ stimulation
    def set_stimulation(self, pulse_width_us: Sequence[float], current_ma: Sequence[float],
                        frequency_hz: Optional[Sequence[float]] = None,
                        pulses_per_period: Optional[Sequence[int]] = None) -> None:
        """Set the delivered pulses of the 8 channels (held until the next call)."""
        # Once per period; plain floats. NaN or negative values deliver nothing.
        pw = [float(x) for x in pulse_width_us]
        cur = [float(x) for x in current_ma]
        if len(pw) != 8 or len(cur) != 8:
            raise ValueError('pulse_width_us and current_ma need 8 values each')
        freq = [self._default_hz] * 8 if frequency_hz is None else \
            [float(x) for x in frequency_hz]
        ppp = [1.0] * 8 if pulses_per_period is None else [float(x) for x in pulses_per_period]
        pw = [x if x > 0.0 else 0.0 for x in pw]     # also maps NaN to 0
        cur = [x if x > 0.0 else 0.0 for x in cur]
        key = (pw, cur, freq, ppp)
        if key == self._last_stimulation:
            return
        self._last_stimulation = key
        count = len(MUSCLES)
        m_pw, m_cur, m_f, m_p = [0.0] * count, [0.0] * count, [0.0] * count, [0.0] * count
        for channel, muscle in enumerate(self.channel_index):
            if muscle >= 0 and pw[channel] * cur[channel] > m_pw[muscle] * m_cur[muscle]:
                m_pw[muscle], m_cur[muscle] = pw[channel], cur[channel]
                m_f[muscle], m_p[muscle] = freq[channel], ppp[channel]
        self.delivered = (np.array(pw), np.array(cur))
        self.muscles.set_stimulation(m_pw, m_cur, m_f, m_p)

    # ------------------------------------------------------------------------- kinematics
    def absolute_angles(self, q: Optional[np.ndarray] = None) -> Tuple[float, ...]:
        """Return each link's angle from the vertical, forward positive (shank..head)."""
        q = self.q if q is None else q
        shank = AXIS_SIGN[0] * q[0]
        thigh = shank + AXIS_SIGN[1] * q[1]
        trunk = thigh + AXIS_SIGN[2] * q[2]
        return shank, thigh, trunk, trunk + AXIS_SIGN[3] * q[3]

    def points(self, q: Optional[np.ndarray] = None) -> Dict[str, Tuple[float, float]]:
        """Return the (x, z) of ankle, knee, hip, shoulder and head top in the world."""
        x, z = 0.0, self.body.ankle_height_m
        result = {'ankle': (x, z)}
        for name, phi, length in zip(('knee', 'hip', 'shoulder', 'head_top'),
                                     self.absolute_angles(q), self._lengths):
            s, c = _u(phi)
            x, z = x + length * s, z + length * c
            result[name] = (x, z)
        return result

    def joint_index(self, name: str) -> int:
        """Return the index in q and v of the contract joint ``name`` (e.g. ``knee_left``)."""
        if name not in JOINT_NAMES:
            raise KeyError(f'unknown joint {name!r}; known: {JOINT_NAMES}')
        return {'ankle': 0, 'knee': 1, 'hip': 2}[name.split('_')[0]]

    def joint_states(self) -> Tuple[Dict[str, float], Dict[str, float]]:
        """Return the true angles and velocities under the contract's joint names."""
        ankle, knee, hip = self.q[0], self.q[1], self.q[2]
        angles = {'hip': hip, 'knee': knee, 'ankle': ankle}
        rates = {'hip': self.v[2], 'knee': self.v[1], 'ankle': self.v[0]}
        return ({f'{j}_{s}': float(angles[j]) for s in ('left', 'right') for j in angles},
                {f'{j}_{s}': float(rates[j]) for s in ('left', 'right') for j in rates})

    # --------------------------------------------------------------------- slow forces
    def _update_slow(self, dt: float) -> None:
        # Once per control period, plain floats: muscle states, spasticity, voluntary arms.
        self.muscles.update(dt)
        q, v = self.q.tolist(), self.v.tolist()
        tau = [0.0, 0.0, 0.0, 0.0]
        if self.options.spasticity:
            speed = abs(v[1])
            for side, sp in enumerate(self._spastic):
                drive = min(1.0, max(0.0, (speed - sp.velocity_threshold_rad_s)
                                     / sp.velocity_threshold_rad_s))
                gain = 1.0 - math.exp(-dt / sp.time_constant_s)
                self.spasm[side] += (drive - self.spasm[side]) * gain
                tau[1] += self._spastic_max[side] * self.spasm[side]
        if self.options.arms:
            self._arm_forces(dt, q, v, tau)
        else:
            self.arm_force, self.arm_moment = (0.0, 0.0), 0.0
        self._tau_slow = tau

    def _arm_forces(self, dt: float, q: list, v: list, tau: list) -> None:
        arm = self.profile.arm_effort
        joints, (sx, sz), (vx, vz), trunk_angle, trunk_rate = self._shoulder_chain(q, v)
        hip_z = joints[2][1]
        # Voluntary support: reacts to knee flexion velocity over comfort, after a lag.
        flexion = max(0.0, v[1] - arm.comfort_velocity_rad_s)
        target = min(arm.share_max, self.conditions.arm_share + arm.reaction_gain_s_rad *
                     self.conditions.arm_reaction_scale * flexion)
        self.arm_share += (target - self.arm_share) * (1.0 - math.exp(-dt / arm.reaction_time_s))
        distance = math.hypot(sx - self.handle[0], sz - self.handle[1])
        reach = min(1.0, max(0.0, (self.reach_m - distance) / ARM_REACH_MARGIN_M + 1.0))
        fz = self.profile.mass_kg * GRAVITY * self.arm_share * reach
        up = min(1.0, max(0.0, (hip_z - self.seated_hip_z) /
                          (self.standing_hip_z - self.seated_hip_z)))
        # Off the seat the arms bring the shoulders over the ankles (x = 0); seated they hold
        # them where the seated posture puts them, blended by the hip's height.
        x_ref = (1.0 - up) * self.seated_shoulder_x
        fx = -arm.horizontal_stiffness_n_m * (sx - x_ref) - arm.horizontal_damping_n_s_m * vx
        fx = reach * max(-arm.horizontal_max_n, min(arm.horizontal_max_n, fx))
        lean_ref = (1.0 - up) * SEATED_TRUNK_LEAN_RAD + up * STANDING_TRUNK_LEAN_RAD
        moment = -arm.trunk_stiffness_nm_rad * (trunk_angle - lean_ref) - \
            arm.trunk_damping_nm_s_rad * trunk_rate
        self.arm_moment = reach * max(-arm.trunk_max_nm, min(arm.trunk_max_nm, moment))
        self.arm_force = (fx, fz)
        # Generalised forces of the shoulder force and trunk moment: s_j ((p - p_j) x F)_y + M.
        for index, (jx, jz) in enumerate(joints):
            tau[index] += AXIS_SIGN[index] * ((sz - jz) * fx - (sx - jx) * fz + self.arm_moment)

    # --------------------------------------------------------------------- fast forces
    def _passive_torques(self, q: Sequence[float], v: Sequence[float]) -> list:
        # Hot path (four times per step): plain floats, parameters pre-packed in __init__.
        if not self.options.passive:
            return [0.0, 0.0, 0.0, 0.0]
        tau = [0.0, 0.0, 0.0, 0.0]
        hunt = self._stop_damping
        for index, (low, high, k_low, k_high, slope, damping) in enumerate(self._passive_pack):
            angle = q[index]
            x_low = slope * (low - angle)
            x_high = slope * (angle - high)
            rate = v[index]
            moment = 0.0
            # Hunt-Crossley style stop damping: the end-of-range moment grows with the rate of
            # going further in (never pulls), so hitting a range end dissipates energy.
            if x_low > EXP_FLOOR:
                moment += k_low * (math.exp(x_low) if x_low <= EXP_KNEE else
                                   _exp_linear(x_low)) * max(0.0, 1.0 - hunt * rate)
            if x_high > EXP_FLOOR:
                moment -= k_high * (math.exp(x_high) if x_high <= EXP_KNEE else
                                    _exp_linear(x_high)) * max(0.0, 1.0 + hunt * rate)
            tau[index] = moment - damping * rate
        tau[3] = -self._neck_k * q[3] - self._neck_d * v[3]
        return tau

    def elastic_energy(self, q: Optional[np.ndarray] = None) -> float:
        """Return the potential energy (J) stored in the passive elastic moments."""
        q = self.q if q is None else q
        if not self.options.passive:
            return 0.0
        total = 0.5 * self.profile.neck_stiffness_nm_rad * q[3] ** 2
        for index, (low, high, k_low, k_high, slope, _) in enumerate(self._passive_pack):
            for k, x in ((k_low, slope * (low - q[index])), (k_high, slope * (q[index] - high))):
                if x > EXP_FLOOR:
                    total += k / slope * _exp_linear_integral(x)
        return total

    def _seat(self, q: Sequence[float], v: Sequence[float], tau: list) -> Tuple[float, float]:
        seat_height, seat_front, stiffness, damping = self._seat_pack
        shank, thigh = AXIS_SIGN[0] * q[0], AXIS_SIGN[0] * q[0] + AXIS_SIGN[1] * q[1]
        ws, wt = AXIS_SIGN[0] * v[0], AXIS_SIGN[0] * v[0] + AXIS_SIGN[1] * v[1]
        ss, cs = _u(shank)
        st, ct = _u(thigh)
        ls, lt = self._lengths[0], self._lengths[1]
        kx, kz = ls * ss, self.body.ankle_height_m + ls * cs
        # Both contact points lie within the tissue offset of the knee-hip segment.
        if min(kz, kz + lt * ct) - SEAT_TISSUE_M > seat_height:
            return 0.0, 0.0
        kvx, kvz = ls * ws * cs, -ls * ws * ss
        total_x = total_z = 0.0
        for fraction in SEAT_POINTS:
            along = fraction * lt
            # Point = knee + along * u(thigh) - tissue * n(thigh), n = (cos, -sin).
            px = kx + along * st - SEAT_TISSUE_M * ct
            pz = kz + along * ct + SEAT_TISSUE_M * st
            depth = seat_height - pz
            if depth <= 0.0 or px > seat_front:
                continue
            pvx = kvx + wt * (along * ct + SEAT_TISSUE_M * st)
            pvz = kvz + wt * (-along * st + SEAT_TISSUE_M * ct)
            fz = max(0.0, stiffness * depth - damping * pvz)
            fx = -SEAT_FRICTION * fz * math.tanh(pvx / FRICTION_VELOCITY_M_S)
            # Generalised forces on ankle and knee: s_j * ((p - p_j) x F)_y.
            tau[0] += AXIS_SIGN[0] * ((pz - self.body.ankle_height_m) * fx - px * fz)
            tau[1] += AXIS_SIGN[1] * ((pz - kz) * fx - (px - kx) * fz)
            total_x += fx
            total_z += fz
        return total_x, total_z

    # ------------------------------------------------------------------------ integration
    def _acceleration(self, q: np.ndarray, v: np.ndarray, slow: list) -> np.ndarray:
        """Return the joint accelerations at (q, v) with the held slow torques ``slow``."""
        return np.array(self._acceleration_list(q.tolist(), v.tolist(), slow))

    def _acceleration_list(self, ql: list, vl: list, slow: list) -> list:
        # Hot path (four times per step): plain floats, one conversion each way.
        tau = self._passive_torques(ql, vl)
        if self.options.seat:
            self.seat_force = self._seat(ql, vl, tau)
        if self.options.arms:
            self.tether_force = self._tether(ql, vl, tau)
        if self.options.muscles:
            # Evaluated at every stage: the eccentric torque-velocity slope is a stiff damper
            # on the light shank, unstable if held over a control period.
            muscle = self.muscles.joint_torques_list(ql, vl)
            total = [a + b + c for a, b, c in zip(slow, tau, muscle)]
        else:
            total = [a + b for a, b in zip(slow, tau)]
        return pin.aba(self.model, self.data, np.array(ql), np.array(vl),
                       np.array(total)).tolist()

    def _shoulder_chain(self, q: Sequence[float], v: Sequence[float]) -> tuple:
        """Return ankle/knee/hip positions, shoulder position and velocity, trunk angle, rate."""
        x, z = 0.0, self.body.ankle_height_m
        vx = vz = phi = rate = 0.0
        joints = []
        for index in range(3):
            joints.append((x, z))
            phi += AXIS_SIGN[index] * q[index]
            rate += AXIS_SIGN[index] * v[index]
            s, c = math.sin(phi), math.cos(phi)
            length = self._lengths[index]
            x, z = x + length * s, z + length * c
            vx, vz = vx + length * rate * c, vz - length * rate * s
        return joints, (x, z), (vx, vz), phi, rate

    def _tether(self, q: Sequence[float], v: Sequence[float], tau: list) -> Tuple[float, float]:
        joints, (x, z), (vx, vz), _, _ = self._shoulder_chain(q, v)
        dx, dz = self.handle[0] - x, self.handle[1] - z
        distance = math.hypot(dx, dz)
        stretch = distance - self.reach_m
        if stretch <= 0.0:
            return 0.0, 0.0
        ux, uz = dx / distance, dz / distance
        opening = -(vx * ux + vz * uz)   # rate at which the shoulder moves away
        pull = max(0.0, ARM_TETHER_STIFFNESS_N_M * stretch + ARM_TETHER_DAMPING_N_S_M * opening)
        fx, fz = pull * ux, pull * uz
        for index, (jx, jz) in enumerate(joints):
            tau[index] += AXIS_SIGN[index] * ((z - jz) * fx - (x - jx) * fz)
        return fx, fz

    def _stiff_engaged(self) -> bool:
        """Return whether the seat (its friction is the stiff part) or a deep range end acts."""
        q = self.q.tolist()
        for index, (low, high, _, _, slope, _) in enumerate(self._passive_pack):
            if slope * (low - q[index]) > STIFF_STOP_X or slope * (q[index] - high) > STIFF_STOP_X:
                return True
        if not self.options.seat:
            return False
        seat_height, seat_front = self._seat_pack[0], self._seat_pack[1]
        shank = AXIS_SIGN[0] * q[0]
        thigh = shank + AXIS_SIGN[1] * q[1]
        knee_x = self._lengths[0] * math.sin(shank)
        knee_z = self.body.ankle_height_m + self._lengths[0] * math.cos(shank)
        st, ct = math.sin(thigh), math.cos(thigh)
        for fraction in SEAT_POINTS:
            along = fraction * self._lengths[1]
            px = knee_x + along * st - SEAT_TISSUE_M * ct
            pz = knee_z + along * ct + SEAT_TISSUE_M * st
            if pz < seat_height + STIFF_MARGIN_M and px < seat_front + STIFF_MARGIN_M:
                return True
        return False

    def _rk4_step(self, q: list, v: list, slow: list, h: float) -> Tuple[list, list]:
        # Classical RK4 on (q, v) in plain floats (4-vectors: faster than numpy here).
        f = self._acceleration_list
        a1 = f(q, v, slow)
        v2 = [x + 0.5 * h * y for x, y in zip(v, a1)]
        a2 = f([x + 0.5 * h * y for x, y in zip(q, v)], v2, slow)
        v3 = [x + 0.5 * h * y for x, y in zip(v, a2)]
        a3 = f([x + 0.5 * h * y for x, y in zip(q, v2)], v3, slow)
        v4 = [x + h * y for x, y in zip(v, a3)]
        a4 = f([x + h * y for x, y in zip(q, v3)], v4, slow)
        c = h / 6.0
        q_next = [x + c * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                  for x, b1, b2, b3, b4 in zip(q, v, v2, v3, v4)]
        v_next = [x + c * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                  for x, b1, b2, b3, b4 in zip(v, a1, a2, a3, a4)]
        return q_next, v_next

    def advance(self, duration_s: float) -> None:
        """Integrate ``duration_s`` with the present stimulation (in control-period chunks)."""
        dt = self.options.dt_s
        remaining = duration_s
        while remaining > 1e-12:
            chunk = min(CONTROL_CHUNK_S, remaining)
            self._update_slow(chunk)
            slow = self._tau_slow
            self._slow_total = slow
            step = dt if self._stiff_engaged() else max(dt, self.options.free_dt_s)
            steps = max(1, int(round(chunk / step)))
            h = chunk / steps
            q, v = self.q.tolist(), self.v.tolist()
            if self.options.integrator == 'rk4':
                for _ in range(steps):
                    q, v = self._rk4_step(q, v, slow, h)
            else:
                for _ in range(steps):
                    a = self._acceleration_list(q, v, slow)
                    v = [x + h * y for x, y in zip(v, a)]
                    q = [x + h * y for x, y in zip(q, v)]
            self.q, self.v = np.array(q), np.array(v)
            self.t += chunk
            remaining -= chunk

    # --------------------------------------------------------------------------- outputs
    def energy(self) -> float:
        """Return the mechanical energy in joules: kinetic, gravity (Pinocchio), elastic."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, self.q, self.v)
        potential = pin.computePotentialEnergy(self.model, self.data, self.q)
        return float(kinetic + potential) + self.elastic_energy()

    def gravity_torques(self, q: Optional[np.ndarray] = None) -> np.ndarray:
        """Return Pinocchio's generalised gravity torques g(q) (the torques that hold q)."""
        q = self.q if q is None else np.asarray(q, float)
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))

    def ground_reaction(self) -> Tuple[float, float, float]:
        """
        Return the ground's force on both feet (Fx, Fz, N) and the COP x from the ankle (m).

        From the moving links' momentum rate (Pinocchio COM acceleration), gravity, seat and arm
        forces, and the foot's moment balance about the ankle (the passive ankle moment is the
        only moment the ankle transmits).
        """
        # Acceleration at the present state, with the forces held over this period.
        a = self._acceleration(self.q, self.v, self._slow_total)
        pin.centerOfMass(self.model, self.data, self.q, self.v, a)
        moving = sum(link.mass_kg for link in self.body.links)
        acom = self.data.acom[0]
        sum_ma = acom * self.data.mass[0]
        hands_x, hands_z = self.hand_force()
        fos_x = sum_ma[0] - self.seat_force[0] - hands_x
        fos_z = sum_ma[2] + moving * GRAVITY - self.seat_force[1] - hands_z
        foot_weight = self.body.foot_mass_kg * GRAVITY
        fx, fz = fos_x, fos_z + foot_weight
        ankle_tau = self._passive_torques(self.q.tolist(), self.v.tolist())[0]
        if fz <= 1e-6:
            self.ground_tension_count += 1
            return fx, fz, 0.0
        foot_x = FOOT_COM_FRACTION * self.body.foot_length_m
        cop = (foot_x * foot_weight - AXIS_SIGN[0] * ankle_tau -
               self.body.ankle_height_m * fx) / fz
        return fx, fz, cop

    def insole_forces(self) -> np.ndarray:
        """Return the six insole cell forces (N): left heel, 1st, 5th, right heel, 1st, 5th."""
        _, fz, cop = self.ground_reaction()
        if fz <= 0.0:
            return np.zeros(6)
        from_heel = cop + HEEL_BEHIND_ANKLE_FRACTION * self.body.foot_length_m
        fore = min(1.0, max(0.0, (from_heel - HEEL_CELL_M) / (FORE_CELL_M - HEEL_CELL_M)))
        side = 0.5 * fz
        cells = [side * (1.0 - fore), 0.5 * side * fore, 0.5 * side * fore]
        return np.array(cells + cells)

    def hand_force(self) -> Tuple[float, float]:
        """Return the total force (x, z; N) the handles exert on the patient through the arms."""
        return (self.arm_force[0] + self.tether_force[0], self.arm_force[1] + self.tether_force[1])

    def handle_forces(self) -> list:
        """
        Return the handles' reaction on the patient: left Fx, Fy, Fz, right Fx, Fy, Fz (N).

        REP 103 axes: x forward, y to the left (lateral, zero in this sagittal model), z up (the
        vertical support, "F_z" in paper 002's text).
        """
        fx, fz = self.hand_force()
        left = self.conditions.arm_left_fraction
        return [left * fx, 0.0, left * fz, (1 - left) * fx, 0.0, (1 - left) * fz]

    def segment_rates(self) -> Dict[str, float]:
        """Return the sagittal angular velocity of pelvis, thighs, shanks, feet (rad/s)."""
        shank = AXIS_SIGN[0] * self.v[0]
        thigh = shank + AXIS_SIGN[1] * self.v[1]
        pelvis = thigh + AXIS_SIGN[2] * self.v[2]
        return {'pelvis': pelvis, 'thigh': thigh, 'shank': shank, 'foot': 0.0}
