"""
The sit-stand-sit plant: the two-legged Pinocchio body of a profile with contacts, arms, muscles.

State: q, v of the 12 coordinates of fes_plant_sim.body (the pelvis floating in the plane, the
neck, and per leg the obliquity joint, hip, knee and ankle), plus the contact states. Each call
of ``advance(duration)`` holds the delivered stimulation; per control period (CONTROL_CHUNK_S) it
updates the slow states (muscle activation and fatigue, spasticity, the voluntary arm effort),
then integrates with classical RK4: a 5 ms step while the seat or a deep range end acts, 10 ms
otherwise. Every stage solves Pinocchio's constrained dynamics (``forwardDynamics``: the mass
matrix and bias forces with the contact rows of the soles and the pelvic obliquity constraint);
muscle torques, seat, taut arms and passive moments are evaluated at every stage.

Forces and why they are where they are:

* floor: fes_plant_sim.contact.Soles, rigid unilateral contacts with Coulomb friction under
  each foot's heel and ball; the feet lift, rock and slide, and never pull;
* seat: fes_plant_sim.contact.Cushion under two points of each thigh (the ischium under the hip,
  and mid-thigh), SEAT_TISSUE_M below the thigh axis;
* arms: paper 000's second branch as a one-sided constraint (straight arms never let the
  shoulder leave the handle by more than upper arm + forearm); and the voluntary effort: the
  hands push the shoulders up by a share of body weight (ArmEffort) that rises with knee
  flexion velocity, and hold the shoulders over a reference (horizontal spring-damper) and the
  trunk upright (a moment through the shoulder girdle), all bounded and faded out when the
  shoulder is at the arms' reach of the handles;
* muscles: fes_plant_sim.muscles, each on its own leg; knee flexor spasticity per side, a
  velocity-dependent flexion torque on that side's knee;
* passive joint moments: double exponential at both ends of each joint's range plus viscous
  damping, per leg; the pelvic obliquity's passive stiffness and damping; the neck has a
  voluntary spring-damper (neck muscles are not paralysed).
"""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional, Sequence, Tuple

from fes_common.contract import (DEFAULT_CHANNEL_MUSCLES, JOINT_NAMES, JOINTS, MUSCLES,
                                 NO_MUSCLE, NUM_CHANNELS, SIDES)
from fes_plant_sim import contact, stage
from fes_plant_sim.body import Body, build_body, HEEL_CONTACT_M, to_urdf
from fes_plant_sim.chain import Chain
from fes_plant_sim.muscles import CURVE, MuscleSet
from fes_plant_sim.patient import Profile
import numpy as np
import pinocchio as pin

GRAVITY = 9.81
CONTROL_CHUNK_S = 0.01          # slow forces are held at most this long (one control period)
SEAT_TISSUE_M = 0.07            # chosen: soft tissue and bone between thigh axis and seat
SEAT_POINTS = (0.0, 0.5)        # contact points at these fractions of the thigh from the hip
ARM_REACH_MARGIN_M = 0.05       # voluntary arm force fades over this margin at full reach
# Straight arms on the handles: paper 000's second branch (handle - forearm - upper arm -
# shoulder) as a one-sided distance constraint, stiff spring-damper when the arms are taut.
ARM_TETHER_STIFFNESS_N_M = 20000.0   # chosen: both straight arms and the shoulder girdle
ARM_TETHER_DAMPING_N_S_M = 800.0     # chosen: near-critical for the body on the arms
SEATED_TRUNK_LEAN_RAD = 0.15    # chosen: the seated trunk leans about 9 deg forward
STANDING_TRUNK_LEAN_RAD = 0.03  # chosen: reference trunk lean of the arms when standing
# Chosen: the patient starts to rise (leaning over the feet) once the quadriceps are a third
# active while the hips are low, and stops at nine tenths of the standing hip height or when
# the quadriceps let go.
RISE_START_HEIGHT, RISE_START_DRIVE = 0.2, 0.3
RISE_END_HEIGHT, RISE_ABANDON_DRIVE = 0.9, 0.1
# Lowering onto the seat after standing, the trunk flexes forward over hips that travel back
# over the seat (the stand-to-sit pattern of able-bodied people, whose trunk flexion peaks
# at 30-45 deg half-way down; e.g. Kralj et al. 1990). Chosen: 35 deg half-way down from nine
# tenths of the standing hip height (above it the standing references hold).
LOWERING_TRUNK_LEAN_RAD = math.radians(35.0)
HIP_HOLD_HEIGHT = 0.5           # chosen: below half height the arms hold the hips' place
# Chosen: a push-up repositions hips that landed more than 3 cm short, to within 1 cm.
REPOSITION_START_M, REPOSITION_END_M = 0.03, 0.01
REPOSITION_SPEED_M_S = 0.2      # chosen: the hips slide back at about 20 cm/s
REPOSITION_DELAY_S = 1.0        # chosen: the patient settles on the seat first
PUSH_UP_LIFT_M = 0.02           # chosen: a push-up lifts the hips 2-4 cm off the seat
# The fine step is used when a range end is this deep (e^2: ~7 times its end moment) or a
# seat contact point is within the margin of the cushion (a coarse step moves about 1 cm).
STIFF_STOP_X = 2.0
STIFF_MARGIN_M = 0.03
# Steps per period are also chosen so that h times the fastest damping rate stays below this
# (RK4 is stable on the negative real axis up to 2.78): the eccentric slope of a strong muscle
# on a straight leg whose feet the floor holds is a damper of several hundred per second.
RK4_DAMPING_LIMIT = 2.2
LANDING_TOLERANCE_M = 2e-4      # a landing sinks at most this deep before its step is split
# Chosen: Hunt-Crossley factor of the range-end moments, 3 (1 - e) / (2 v) for a restitution e
# of about 0.4 when a joint reaches its end at 2 rad/s.
STOP_DAMPING_S_RAD = 0.5
# Insole cell positions along the foot from the heel, m (docs/contracts.md).
HEEL_CELL_M, FORE_CELL_M = 0.02, 0.165


@dataclass(frozen=True)
class PlantOptions:
    """Switches for the physics checks, and the integration step."""

    muscles: bool = True
    passive: bool = True       # elastic joint moments, obliquity and neck springs (conservative)
    damping: bool = True       # joint, obliquity and neck viscous damping
    seat: bool = True
    arms: bool = True
    spasticity: bool = True
    ground: bool = True        # the floor (off: the body is in the air)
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


@dataclass
class Forces:
    """The external forces on the body at the start of a step (N; x forward, z up)."""

    sole_normal: np.ndarray      # per sole point: heel left, ball left, heel right, ball right
    sole_horizontal: np.ndarray  # per foot
    seat_x: np.ndarray           # per thigh point: ischium left, mid-thigh left, then right
    seat_z: np.ndarray
    tether: Tuple[float, float]  # straight arms at the shoulder


def _exp_linear_integral(x: np.ndarray) -> np.ndarray:
    """Return the integral of stage.exp_linear from -infinity to x (its potential energy)."""
    d = np.maximum(x - stage.EXP_KNEE, 0.0)
    return np.where(x <= stage.EXP_KNEE, np.exp(np.minimum(x, stage.EXP_KNEE)),
                    math.exp(stage.EXP_KNEE) * (1.0 + d + 0.5 * d * d))


class Plant:
    """One patient in the sit-stand-sit task, integrated without ROS."""

    def __init__(self, profile: Profile, options: PlantOptions = PlantOptions(),
                 conditions: Optional[TrialConditions] = None,
                 channel_muscles: Sequence[str] = DEFAULT_CHANNEL_MUSCLES) -> None:
        if len(channel_muscles) != NUM_CHANNELS:
            raise ValueError(f'channel_muscles needs {NUM_CHANNELS} entries, '
                             f'got {len(channel_muscles)}')
        for name in channel_muscles:
            if name != NO_MUSCLE and name not in MUSCLES:
                raise ValueError(f'channel_muscles: unknown muscle {name!r}; expected one of '
                                 f'{list(MUSCLES)} or {NO_MUSCLE}')
        self.profile = profile
        self.options = options
        self.evaluations = 0     # integration stages (and other evaluations) so far
        self.conditions = conditions or TrialConditions.nominal(profile)
        self.body: Body = build_body(profile)
        self.urdf = to_urdf(self.body, profile.name)
        self.model = pin.buildModelFromXML(self.urdf)
        self.data = self.model.createData()
        self.nv = self.model.nv
        self.index = {self.model.names[i]: self.model.joints[i].idx_v
                      for i in range(1, self.model.njoints)}
        self.ix, self.iz, self.ip = (self.index[n] for n in ('pelvis_x', 'pelvis_z',
                                                             'pelvis_pitch'))
        self.ineck = self.index['neck']
        self.carriers = np.array([self.index[f'obliquity_{s}'] for s in SIDES])
        self.joints = np.array([self.index[n] for n in JOINT_NAMES])   # contract order
        self.knees = np.array([self.index[f'knee_{s}'] for s in SIDES])
        self._knee_index = [int(k) for k in self.knees]
        self._quadriceps = [MUSCLES.index(f'quadriceps_{s}') for s in SIDES]
        self.channel_index = [MUSCLES.index(n) if n != NO_MUSCLE else -1
                              for n in channel_muscles]
        self.muscles = MuscleSet(profile.muscles, profile.reference_current_ma,
                                 self.conditions.strength_scale, self.index, self.nv)
        self._default_hz = float(self.muscles.reference_hz[0])
        seg = profile.segments
        env = profile.environment
        body = self.body
        # The obliquity constraint: obliquity_left + obliquity_right = 0, a row the contact
        # chain carries after its points' rows.
        self._obliquity_row = np.zeros((1, self.nv))
        self._obliquity_row[0, self.carriers] = 1.0
        legs = range(len(SIDES))
        # The contact points: the soles (heel and ball per foot), then the seat's (per thigh).
        soles = [('foot', leg, *point) for leg in legs for point in body.sole_points()]
        seat = [('thigh', leg, -SEAT_TISSUE_M, -f * seg.thigh_m) for leg in legs
                for f in SEAT_POINTS]
        self.contact_points = soles + seat
        self.chain = Chain(body, self.index, self.nv, self.contact_points,
                           self._obliquity_row)
        n = len(soles) + len(seat)
        self._sole_x, self._sole_z = np.arange(len(soles)), n + np.arange(len(soles))
        self._seat_x = len(soles) + np.arange(len(seat))
        self._seat_z = n + self._seat_x
        self._seat_rows = np.concatenate((self._seat_x, self._seat_z))
        # Joint centres, for outputs: hip, knee, ankle of each leg.
        self.joint_chain = Chain(body, self.index, self.nv,
                                 [(link, leg, 0.0, 0.0) for leg in legs
                                  for link in ('thigh', 'shank', 'foot')])
        # body_pose: every coordinate of the model by URDF joint name, in the model's order.
        joints = range(1, self.model.njoints)
        self._pose_names = [self.model.names[j] for j in joints]
        self._pose_index = np.array([self.model.joints[j].idx_q for j in joints], np.int64)
        self.handle = (env.handle_forward_m, env.handle_height_m)
        self.reach_m = seg.upper_arm_m + seg.forearm_m
        self.seated_hip_z = env.seat_height_m + SEAT_TISSUE_M
        self.standing_hip_z = seg.ankle_height_m + seg.shank_m + seg.thigh_m
        self.seated_hip_x = -seg.thigh_m
        self._weight = profile.mass_kg * GRAVITY
        self.seated_shoulder_x = self.seated_hip_x + seg.trunk_m * math.sin(SEATED_TRUNK_LEAN_RAD)
        # Passive moments of the six leg joints (contract order), vectorised.
        damp = 1.0 if options.damping else 0.0
        specs = [profile.passive[name.split('_')[0]] for name in JOINT_NAMES]
        self._low = np.array([p.low_rad for p in specs])
        self._high = np.array([p.high_rad for p in specs])
        self._k_low = np.array([p.k_low_nm for p in specs])
        self._k_high = np.array([p.k_high_nm for p in specs])
        self._slope = np.array([p.slope_per_rad for p in specs])
        self._joint_damping = damp * np.array([p.damping_nm_s_rad for p in specs])
        self._p_table = np.array([self._low, self._high, self._k_low, self._k_high, self._slope,
                                  self._joint_damping])
        self._stop_damping = damp * STOP_DAMPING_S_RAD
        self._neck = (profile.neck_stiffness_nm_rad, damp * profile.neck_damping_nm_s_rad)
        width = body.hip_width_m
        self._obliquity = (profile.obliquity_stiffness_nm_rad / width ** 2,
                           damp * profile.obliquity_damping_nm_s_rad / width ** 2)
        self._spastic = [profile.spasticity[side] for side in SIDES]
        self._spastic_max = [profile.muscles[f'hamstrings_{side}'].max_torque_nm * sp.gain *
                             self.conditions.spasticity_scale
                             for side, sp in zip(SIDES, self._spastic)]
        self.soles = contact.Soles(env.ground_friction, self._sole_x, self._sole_z, [2 * n],
                                   2 * n + 1)
        # Each thigh's cushion stiffness is shared by its contact points.
        self.cushion = contact.Cushion(env.seat_height_m, env.seat_front_m,
                                       env.seat_stiffness_n_m / len(SEAT_POINTS),
                                       env.seat_damping_s_m, 2 * len(SEAT_POINTS))
        self._stage_parameters()
        self.reset('seated')

    # ----------------------------------------------------------------- state and postures
    def posture(self, ankle: float, knee: float, hip: float, neck: float = 0.0) -> np.ndarray:
        """Return q with both legs at these angles (rad) and both feet flat, ankles at x = 0."""
        seg = self.profile.segments
        shank = ankle                 # the foot flat: the shank's angle is the dorsiflexion
        thigh = shank - knee
        pitch = thigh + hip
        knee_x, knee_z = seg.shank_m * math.sin(shank), seg.ankle_height_m + \
            seg.shank_m * math.cos(shank)
        hip_x, hip_z = knee_x + seg.thigh_m * math.sin(thigh), knee_z + \
            seg.thigh_m * math.cos(thigh)
        q = np.zeros(self.nv)
        q[[self.ix, self.iz, self.ip, self.ineck]] = hip_x, hip_z, pitch, neck
        for side in SIDES:
            for name, value in (('ankle', ankle), ('knee', knee), ('hip', hip)):
                q[self.index[f'{name}_{side}']] = value
        return q

    def seated_posture(self) -> np.ndarray:
        """Return q seated: shanks vertical, thighs horizontal, trunk leaning slightly forward."""
        return self.posture(0.0, 0.5 * math.pi, 0.5 * math.pi + SEATED_TRUNK_LEAN_RAD)

    def standing_posture(self) -> np.ndarray:
        """Return q standing: knees and hips nearly straight, trunk upright."""
        return self.posture(0.02, 0.03, 0.01 + STANDING_TRUNK_LEAN_RAD)

    def reset(self, posture: str = 'seated', q: Optional[Sequence[float]] = None,
              v: Optional[Sequence[float]] = None) -> None:
        """Reset time, state, contacts, muscles (rested, relaxed), spasticity and arm effort."""
        if q is None:
            if posture not in ('seated', 'standing'):
                raise ValueError(f"posture must be 'seated' or 'standing', got {posture!r}")
            self.q = self.seated_posture() if posture == 'seated' else self.standing_posture()
        else:
            self.q = np.array(q, float)
        self.v = np.zeros(self.nv) if v is None else np.array(v, float)
        self.t = 0.0
        self.muscles.rest()
        self.spasm = [0.0, 0.0]
        self.arm_share = self.conditions.arm_share
        self.rising = False
        self.stood = False       # stood up since the last rise began (lowering follows)
        self.repositioning = False
        self.landed_s = 0.0      # how long the hips have been on the seat since standing
        self.arm_force = (0.0, 0.0)
        self.arm_moment = 0.0
        self._tau_slow = np.zeros(self.nv)
        points = self.chain.evaluate(self.q, self.v)
        if self.options.ground:
            self.soles.reset(points.position[self._sole_x])
        else:
            self.soles.disable()
        self.cushion.reset(points.position[self._seat_x])
        self._set_forces(self._zero_forces())
        self.min_sole_force_n = 0.0     # the most negative normal force any stage saw
        self.delivered = (np.zeros(NUM_CHANNELS), np.zeros(NUM_CHANNELS))
        self._last_stimulation: Optional[Tuple[List[float], ...]] = None
        self._cache: Optional[Forces] = None

    def _zero_forces(self) -> Forces:
        count = 2 * len(SEAT_POINTS)
        return Forces(np.zeros(4), np.zeros(2), np.zeros(count), np.zeros(count), (0.0, 0.0))

    def joint_index(self, name: str) -> int:
        """Return the index in q and v of the contract joint ``name`` (e.g. ``knee_left``)."""
        if name not in JOINT_NAMES:
            raise KeyError(f'unknown joint {name!r}; known: {JOINT_NAMES}')
        return self.index[name]

    # ------------------------------------------------------------------------ stimulation
    def set_stimulation(self, pulse_width_us: Sequence[float], current_ma: Sequence[float],
                        frequency_hz: Optional[Sequence[float]] = None,
                        pulses_per_period: Optional[Sequence[int]] = None) -> None:
        """Set the delivered pulses of the 8 channels (held until the next call)."""
        # Once per period; plain floats. NaN or negative values deliver nothing.
        pw = [float(x) for x in pulse_width_us]
        cur = [float(x) for x in current_ma]
        if len(pw) != NUM_CHANNELS or len(cur) != NUM_CHANNELS:
            raise ValueError(f'pulse_width_us and current_ma need {NUM_CHANNELS} values each')
        freq = [self._default_hz] * NUM_CHANNELS if frequency_hz is None else \
            [float(x) for x in frequency_hz]
        ppp = [1.0] * NUM_CHANNELS if pulses_per_period is None else \
            [float(x) for x in pulses_per_period]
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
    def points(self, q: Optional[np.ndarray] = None) -> Dict[str, Tuple[float, float]]:
        """Return the (x, z) of the pelvis, shoulder, head top and each side's joints and sole."""
        q = self.q if q is None else np.asarray(q, float)
        zero = np.zeros(self.nv)
        joints = self.joint_chain.evaluate(q, zero).position
        contacts = self.chain.evaluate(q, zero).position
        seg = self.profile.segments
        pitch, neck = q[self.ip], q[self.ineck]
        ox, oz = q[self.ix], q[self.iz]
        sx, sz = ox + seg.trunk_m * math.sin(pitch), oz + seg.trunk_m * math.cos(pitch)
        result = {'pelvis': (float(ox), float(oz)), 'shoulder': (float(sx), float(sz)),
                  'head_top': (float(sx + seg.head_neck_m * math.sin(pitch + neck)),
                               float(sz + seg.head_neck_m * math.cos(pitch + neck)))}
        n, m = self.joint_chain.count, self.chain.count
        for leg, side in enumerate(SIDES):
            for k, name in enumerate(JOINTS):
                i = 3 * leg + k
                result[f'{name}_{side}'] = (float(joints[i]), float(joints[n + i]))
            for k, name in enumerate(('heel', 'ball')):
                i = 2 * leg + k
                result[f'{name}_{side}'] = (float(contacts[i]), float(contacts[m + i]))
        return result

    def joint_states(self) -> Tuple[Dict[str, float], Dict[str, float]]:
        """Return the true angles and velocities under the contract's joint names."""
        angles, rates = self.q[self.joints].tolist(), self.v[self.joints].tolist()
        return dict(zip(JOINT_NAMES, angles)), dict(zip(JOINT_NAMES, rates))

    def body_pose(self) -> Dict[str, float]:
        """Return every coordinate of the model by URDF joint name (m or rad): the body's pose."""
        return dict(zip(self._pose_names, self.q[self._pose_index].tolist()))

    # --------------------------------------------------------------------- slow forces
    def _update_slow(self, dt: float) -> None:
        # Once per control period: muscle states, spasticity, voluntary arms.
        self.muscles.update(dt)
        tau = np.zeros(self.nv)
        if self.options.spasticity:
            for side, sp in enumerate(self._spastic):
                speed = abs(float(self.v[self.knees[side]]))
                drive = min(1.0, max(0.0, (speed - sp.velocity_threshold_rad_s)
                                     / sp.velocity_threshold_rad_s))
                gain = 1.0 - math.exp(-dt / sp.time_constant_s)
                self.spasm[side] += (drive - self.spasm[side]) * gain
                tau[self.knees[side]] += self._spastic_max[side] * self.spasm[side]
        if self.options.arms:
            self._arm_forces(dt, tau)
        else:
            self.arm_force, self.arm_moment = (0.0, 0.0), 0.0
        self._tau_slow = tau

    def _shoulder(self, q: np.ndarray, v: np.ndarray) -> Tuple[float, ...]:
        """Return the shoulder's x, z, vx, vz and its lever arm (x, z) from the pelvis origin."""
        length = self.profile.segments.trunk_m
        pitch, rate = float(q[self.ip]), float(v[self.ip])
        rx, rz = length * math.sin(pitch), length * math.cos(pitch)
        return (float(q[self.ix]) + rx, float(q[self.iz]) + rz, float(v[self.ix]) + rate * rz,
                float(v[self.iz]) - rate * rx, rx, rz)

    def _update_intent(self, dt: float, up: float, drive: float, forward: float) -> None:
        """
        Update what the patient is doing with the arms: rising, lowering, repositioning.

        ``up``: the hips' height between seated (0) and standing (1); ``drive``: the mean
        quadriceps activation; ``forward``: how far the hips are forward of their seated place.
        To rise, the patient leans over the feet from the moment the quadriceps are driven
        while seated, until standing or until they let go. Having stood, the patient lowers;
        settled on the seat with the hips short of their seated place, the patient repositions
        with a push-up (the arms take the weight off the seat and the hips slide back, as
        seated wheelchair users do), and sits back down on that place.
        """
        if not self.rising and up < RISE_START_HEIGHT and drive > RISE_START_DRIVE:
            self.rising, self.stood, self.repositioning = True, False, False
        elif self.rising and (up > RISE_END_HEIGHT or drive < RISE_ABANDON_DRIVE):
            self.rising = False
        if up > RISE_END_HEIGHT:
            self.stood = True
        seat_z = self._seat_total[1]
        landed = self.stood and not self.rising and up < RISE_START_HEIGHT and seat_z > 0.0
        self.landed_s = self.landed_s + dt if landed else 0.0
        if landed and self.landed_s >= REPOSITION_DELAY_S:
            if forward > REPOSITION_START_M:
                self.repositioning = True
            elif not self.repositioning:
                self.stood = False
        if self.repositioning and forward <= REPOSITION_END_M and \
                seat_z > 0.5 * (1.0 - self.conditions.arm_share) * self._weight:
            self.repositioning, self.stood = False, False

    def _arm_forces(self, dt: float, tau: np.ndarray) -> None:
        arm = self.profile.arm_effort
        sx, sz, vx, _, rx, rz = self._shoulder(self.q, self.v)
        hip_x, hip_z, hip_vx = float(self.q[self.ix]), float(self.q[self.iz]), \
            float(self.v[self.ix])
        trunk_angle, trunk_rate = float(self.q[self.ip]), float(self.v[self.ip])
        up = min(1.0, max(0.0, (hip_z - self.seated_hip_z) /
                          (self.standing_hip_z - self.seated_hip_z)))
        activation = self.muscles.activation
        drive = 0.5 * (float(activation[self._quadriceps[0]]) +
                       float(activation[self._quadriceps[1]]))
        forward = hip_x - self.seated_hip_x
        self._update_intent(dt, up, drive, forward)
        lifting = self.repositioning and forward > REPOSITION_END_M
        # Voluntary support: reacts to knee flexion velocity over comfort (the faster knee),
        # after a lag; in a push-up, all the arms can until the hips are just off the seat.
        left, right = self._knee_index
        flexion = max(0.0, max(float(self.v[left]), float(self.v[right])) -
                      arm.comfort_velocity_rad_s)
        lift = min(1.0, max(0.0, (self.seated_hip_z + 2.0 * PUSH_UP_LIFT_M - hip_z) /
                            PUSH_UP_LIFT_M))
        target = arm.share_max * lift if lifting else min(
            arm.share_max, self.conditions.arm_share + arm.reaction_gain_s_rad *
            self.conditions.arm_reaction_scale * flexion)
        self.arm_share += (target - self.arm_share) * (1.0 - math.exp(-dt / arm.reaction_time_s))
        distance = math.hypot(sx - self.handle[0], sz - self.handle[1])
        reach = min(1.0, max(0.0, (self.reach_m - distance) / ARM_REACH_MARGIN_M + 1.0))
        fz = self._weight * self.arm_share * reach
        # Horizontally: the arms hold the shoulders over the ankles (x = 0) standing and where
        # the seated posture puts them seated, blended by the hip's height; rising, the
        # shoulders go forward over the feet (a sit-to-stand needs the centre of mass over them
        # before seat-off); lowering, the arms aim the hips at their seated place (blended in
        # below nine tenths of the standing height, alone below half of it); a push-up moves
        # the hips back at a voluntary speed, slowing into place. The trunk: upright standing,
        # leaning slightly seated, leaning forward over the hips while lowering and over the
        # hands in a push-up (the handles are in front).
        lean_ref = (1.0 - up) * SEATED_TRUNK_LEAN_RAD + up * STANDING_TRUNK_LEAN_RAD
        if self.repositioning:
            speed = REPOSITION_SPEED_M_S * min(1.0, max(-1.0, forward / REPOSITION_START_M))
            error, rate = 0.0, hip_vx + speed
            lean_ref = LOWERING_TRUNK_LEAN_RAD
        elif self.rising:
            lean = max(up, min(1.0, drive))
            error, rate = sx - (1.0 - lean) * self.seated_shoulder_x, vx
        else:
            error, rate = sx - (1.0 - up) * self.seated_shoulder_x, vx
            if self.stood and self.landed_s == 0.0:
                # Lowering, until the seat takes the weight.
                low = min(1.0, max(0.0, (RISE_END_HEIGHT - up) / (RISE_END_HEIGHT -
                                                                  HIP_HOLD_HEIGHT)))
                error += low * ((hip_x - (1.0 - up) * self.seated_hip_x) - error)
                rate += low * (hip_vx - rate)
                down = min(1.0, up / RISE_END_HEIGHT)
                lean_ref += (LOWERING_TRUNK_LEAN_RAD - lean_ref) * 4.0 * down * (1.0 - down)
        fx = -arm.horizontal_stiffness_n_m * error - arm.horizontal_damping_n_s_m * rate
        fx = reach * max(-arm.horizontal_max_n, min(arm.horizontal_max_n, fx))
        moment = -arm.trunk_stiffness_nm_rad * (trunk_angle - lean_ref) - \
            arm.trunk_damping_nm_s_rad * trunk_rate
        self.arm_moment = reach * max(-arm.trunk_max_nm, min(arm.trunk_max_nm, moment))
        self.arm_force = (fx, fz)
        # A force at the shoulder and a moment on the trunk: the root's generalised forces.
        tau[self.ix] += fx
        tau[self.iz] += fz
        tau[self.ip] += rz * fx - rx * fz + self.arm_moment

    # --------------------------------------------------------------------- fast forces
    def _passive(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        stiffness, damping = self._neck
        k, c = self._obliquity
        stage.passive_moments(q, v, self.joints, self._p_table, self._stop_damping, self.ineck,
                              stiffness, damping, self.carriers[0], self.carriers[1], k, c, tau)

    def elastic_energy(self, q: Optional[np.ndarray] = None) -> float:
        """Return the potential energy (J) stored in the passive elastic moments."""
        q = self.q if q is None else q
        if not self.options.passive:
            return 0.0
        angle = q[self.joints]
        total = self._k_low / self._slope * _exp_linear_integral(self._slope * (self._low - angle))
        total = total + self._k_high / self._slope * _exp_linear_integral(
            self._slope * (angle - self._high))
        spread = q[self.carriers[0]] - q[self.carriers[1]]
        return float(np.sum(total) + 0.5 * self._neck[0] * q[self.ineck] ** 2 +
                     0.5 * self._obliquity[0] * spread ** 2)

    def _tether(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> Tuple[float, float]:
        f = self._floats
        return stage.tether(q, v, self.ix, self.iz, self.ip, f[stage.F_TRUNK],
                            f[stage.F_HANDLE_X], f[stage.F_HANDLE_Z], f[stage.F_REACH],
                            f[stage.F_TETHER_K], f[stage.F_TETHER_C], tau)

    # ------------------------------------------------------------------------ integration
    def _stage_parameters(self) -> None:
        """Pack the constants of the compiled stage (fes_plant_sim.stage) and its buffers."""
        options, env = self.options, self.profile.environment
        ints = np.zeros(stage.INT_COUNT, np.int64)
        ints[[stage.I_IX, stage.I_IZ, stage.I_IP, stage.I_NECK]] = (self.ix, self.iz, self.ip,
                                                                    self.ineck)
        ints[[stage.I_CAR0, stage.I_CAR1]] = self.carriers
        ints[stage.I_POINTS], ints[stage.I_SOLES] = self.chain.count, len(self._sole_x)
        ints[stage.I_MUSCLES] = options.muscles
        ints[stage.I_PASSIVE] = options.passive or options.damping
        ints[stage.I_SEAT], ints[stage.I_ARMS] = options.seat, options.arms
        ints[stage.I_GROUND] = options.ground
        floats = np.zeros(stage.FLOAT_COUNT)
        cushion = self.cushion.parameters()
        for index, value in (
                (stage.F_STOP_DAMPING, self._stop_damping), (stage.F_NECK_K, self._neck[0]),
                (stage.F_NECK_C, self._neck[1]), (stage.F_OBLIQUITY_K, self._obliquity[0]),
                (stage.F_OBLIQUITY_C, self._obliquity[1]),
                (stage.F_HANDLE_X, self.handle[0]), (stage.F_HANDLE_Z, self.handle[1]),
                (stage.F_REACH, self.reach_m), (stage.F_TRUNK, self.profile.segments.trunk_m),
                (stage.F_TETHER_K, ARM_TETHER_STIFFNESS_N_M),
                (stage.F_TETHER_C, ARM_TETHER_DAMPING_N_S_M),
                (stage.F_BAUMGARTE, contact.BAUMGARTE_RATE_1_S),
                (stage.F_HILL, CURVE[0]), (stage.F_ECCENTRIC_ASYMPTOTE, CURVE[1]),
                (stage.F_ECCENTRIC_SLOPE, CURVE[2]),
                (stage.F_RELEASE_TOLERANCE, contact.RELEASE_TOLERANCE_N),
                (stage.F_LANDING_TOLERANCE, LANDING_TOLERANCE_M),
                (stage.F_GROUND_FRICTION, env.ground_friction)):
            floats[index] = value
        floats[[stage.F_SEAT_HEIGHT, stage.F_SEAT_FRONT, stage.F_SEAT_K, stage.F_SEAT_C,
                stage.F_SEAT_FRICTION, stage.F_SHEAR_K, stage.F_SHEAR_C]] = cushion
        self._ints, self._floats = ints, floats
        rows = self.chain.rows
        # State rows q0, v0, then the stage's q and v; RK4 sums; work arrays; outputs.
        self._x = np.zeros((4, self.nv))
        self._acc = np.zeros((2, self.nv))
        self._pvd = np.zeros((3, rows))
        self._jac = np.zeros((rows, self.nv))
        self._tau = np.zeros(self.nv)
        self._a = np.zeros(self.nv)
        self._lam = np.zeros(rows)
        self._out = np.zeros(stage.OUT_COUNT)
        self._rate_guess = np.ones(self.nv)
        # Pinocchio's mass matrix (as its C-ordered transpose) and bias forces, views that crba
        # and nonLinearEffects update in place.
        self._mass, self._bias = self.data.M.T, self.data.nle

    def _stage_arguments(self) -> tuple:
        """Return the compiled stage's arguments after (s, h), as they stand for this step."""
        chain, muscles = self.chain, self.muscles
        return (self._x, self._acc, self._mass, self._bias, self._tau_slow, self._ints,
                self._floats, self.soles.rows(), self.soles.target, self.soles.slide_force,
                self.soles.touching, self.cushion.anchor_x, chain.angles, chain.a_sin,
                chain.a_cos, chain.fixed, chain.carrier, muscles.angle_index,
                muscles.torque_table(), muscles.action, self.joints, self._p_table, self._pvd,
                self._jac, self._tau, self._a, self._lam, self._out)

    def _stage(self, s: int, h: float, arguments: Optional[tuple] = None) -> int:
        """Run RK4 stage ``s`` of a step of ``h`` from the state in x[2], x[3] (compiled)."""
        self.evaluations += 1
        x = self._x
        pin.crba(self.model, self.data, x[2])
        pin.nonLinearEffects(self.model, self.data, x[2], x[3])
        return stage.stage(s, h, *(arguments or self._stage_arguments()))

    def _first_stage(self, h: float) -> int:
        """Evaluate stage 0 at (x[0], x[1]) under the present contact set."""
        x = self._x
        x[2] = x[0]
        x[3] = x[1]
        self._ints[stage.I_SLIDING] = self.soles.sliding.any()
        return self._stage(0, h)

    def _evaluate(self, q: np.ndarray, v: np.ndarray) -> Tuple[np.ndarray, tuple]:
        """Return the accelerations at (q, v) and (constraint forces, points, seat, arm pull)."""
        self._x[0], self._x[1] = q, v
        self._first_stage(0.0)
        k = len(self.soles.rows())
        out = self._out
        seat = (out[stage.O_SEAT_X:stage.O_SEAT_X + 4].copy(),
                out[stage.O_SEAT_Z:stage.O_SEAT_Z + 4].copy())
        return self._a.copy(), (self._lam[:k].copy(), self.chain.evaluate(q, v), seat,
                                (out[stage.O_TETHER], out[stage.O_TETHER + 1]))

    def _start_step(self, h: float) -> None:
        """Settle the contact set at a step's start (lift-offs, slips) and run stage 0."""
        status = self._first_stage(h)
        for _ in range(8):
            if status != stage.RELEASE:
                break
            # A point pulls or a foot leaves its friction cone: the soles decide which.
            x = self._pvd[0, self._sole_x].copy()
            if not self.soles.release(self._lam[:len(self.soles.rows())].copy(), x):
                break
            status = self._first_stage(h)
        if self.soles.sliding.any():
            lam = self._lam[:len(self.soles.rows())].copy()
            x, vx = self._pvd[0, self._sole_x].copy(), self._pvd[1, self._sole_x].copy()
            self.soles.hold_slides(lam, x, vx)
            self._first_stage(h)
        self.min_sole_force_n = min(self.min_sole_force_n,
                                    float(self._out[stage.O_MIN_NORMAL]))

    def _land(self) -> None:
        """Land the free sole points that reached the floor (plastic impacts)."""
        pos = self._pvd[0]
        x = pos[self._sole_x].copy()
        if not self.soles.land(x, pos[self._sole_z].copy()):
            return
        for _ in range(8):
            v_after = pin.impulseDynamics(self.model, self.data, self.q, self.v,
                                          self._jac[self.soles.rows()], 0.0, 0.0).copy()
            if not self.soles.lift_pulled(self.data.impulse_c, x):
                break
        self.v = v_after

    def _period_steps(self, chunk: float) -> int:
        """Return the RK4 steps for the coming period (stage.period_steps: stiffness, damping)."""
        chain, muscles = self.chain, self.muscles
        pin.crba(self.model, self.data, self.q)
        return stage.period_steps(self.q, self.v, self._mass, self._ints, self._floats,
                                  self.soles.rows(), self.soles.touching, chain.angles,
                                  chain.a_sin, chain.a_cos, chain.fixed, chain.carrier,
                                  muscles.angle_index, muscles.torque_table(), self.joints,
                                  self._p_table, self._rate_guess, self._pvd, self._jac, chunk,
                                  self.options.dt_s, self.options.free_dt_s, STIFF_STOP_X,
                                  STIFF_MARGIN_M, RK4_DAMPING_LIMIT)

    def _rk4(self, h: float) -> int:
        """One classical RK4 step from (q, v); return the compiled stage's end status."""
        self._x[0], self._x[1] = self.q, self.v
        self._start_step(h)
        # The contact set is fixed from here to the step's end.
        arguments = self._stage_arguments()
        self._stage(1, h, arguments)
        self._stage(2, h, arguments)
        status = self._stage(3, h, arguments)
        self.q, self.v = self._x[2].copy(), self._x[3].copy()
        return status

    def _rk4_step(self, h: float, splits: int = 3) -> None:
        """One RK4 step; a free sole point that would sink into the floor lands on time."""
        q, v = self.q, self.v
        status = self._rk4(h)
        if status == stage.SINKING:
            if splits > 0:
                # Linear estimate of the landing time within the step, then the rest of it.
                z = self._pvd[0, self._sole_z]
                before = self._out[stage.O_SOLE_Z0:stage.O_SOLE_Z0 + len(self._sole_z)]
                sinking = (~self.soles.touching) & (z < -LANDING_TOLERANCE_M)
                fall = np.maximum(before[sinking] - z[sinking], 1e-12)
                share = min(1.0, max(0.05, float(np.min(before[sinking] / fall))))
                self.q, self.v = q, v
                self._rk4_step(share * h, splits - 1)
                self._rk4_step((1.0 - share) * h, splits - 1)
                return
            if self.options.seat:
                pos, vel = self._pvd[0], self._pvd[1]
                self.cushion.slide_anchors(pos[self._seat_x], pos[self._seat_z],
                                           vel[self._seat_x], vel[self._seat_z])
            self._land()
        elif status == stage.LANDING:
            self._land()

    def advance(self, duration_s: float) -> None:
        """Integrate ``duration_s`` with the present stimulation (in control-period chunks)."""
        remaining = duration_s
        while remaining > 1e-12:
            chunk = min(CONTROL_CHUNK_S, remaining)
            self._update_slow(chunk)
            steps = self._period_steps(chunk)
            h = chunk / steps
            for index in range(steps):
                self._rk4_step(h)
                if index == 0:
                    self._record_forces()
            self.t += chunk
            remaining -= chunk
        self._cache = None

    def _record_forces(self) -> None:
        """Keep the external forces at the last step's start (its stage 0)."""
        out = self._out
        soles = len(self._sole_x)
        self._set_forces(Forces(
            out[stage.O_NORMAL:stage.O_NORMAL + soles].copy(),
            out[stage.O_HORIZONTAL:stage.O_HORIZONTAL + soles // 2].copy(),
            out[stage.O_SEAT_X:stage.O_SEAT_X + 4].copy(),
            out[stage.O_SEAT_Z:stage.O_SEAT_Z + 4].copy(),
            (float(out[stage.O_TETHER]), float(out[stage.O_TETHER + 1]))))

    def _set_forces(self, forces: Forces) -> None:
        self.forces = forces
        self._seat_total = (float(forces.seat_x.sum()), float(forces.seat_z.sum()))

    # --------------------------------------------------------------------------- outputs
    def current_forces(self) -> Forces:
        """Return the external forces at the present state (evaluated once per state)."""
        forces = self._cache
        if forces is None:
            self._x[0], self._x[1] = self.q, self.v
            self._start_step(0.0)
            self._record_forces()
            forces = self._cache = self.forces
        return forces

    @property
    def seat_force(self) -> Tuple[float, float]:
        """Return the seat's total force on the body (x, z; N) at the last step's start."""
        return self._seat_total

    def seat_forces_per_side(self) -> np.ndarray:
        """Return the seat's vertical force under each thigh (N), left then right."""
        return self.forces.seat_z.reshape(len(SIDES), -1).sum(axis=1)

    def energy(self) -> float:
        """Return the mechanical energy in joules: kinetic, gravity (Pinocchio), elastic."""
        kinetic = pin.computeKineticEnergy(self.model, self.data, self.q, self.v)
        potential = pin.computePotentialEnergy(self.model, self.data, self.q)
        return float(kinetic + potential) + self.elastic_energy()

    def gravity_torques(self, q: Optional[np.ndarray] = None) -> np.ndarray:
        """Return Pinocchio's generalised gravity torques g(q) (the torques that hold q)."""
        q = self.q if q is None else np.asarray(q, float)
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q))

    def ground_reaction(self) -> np.ndarray:
        """
        Return the floor's force on each foot: rows left, right; columns Fx, Fz (N), COP x (m).

        The centre of pressure is in world x (the ankles stand at 0); NaN for a foot in the air.
        """
        return self._ground_reaction(self._sole_x_positions())

    def _sole_x_positions(self) -> np.ndarray:
        """Return the x of each sole point (heel, ball per side) at the present q."""
        return self.chain.evaluate(self.q, self.v).position[self._sole_x]

    def _ground_reaction(self, x: np.ndarray) -> np.ndarray:
        """ground_reaction with the soles' x positions (heel, ball per side) given."""
        forces = self.current_forces()
        result = np.zeros((len(SIDES), 3))
        for foot in range(len(SIDES)):
            span = slice(2 * foot, 2 * foot + 2)
            fz = float(np.sum(forces.sole_normal[span]))
            cop = float(np.dot(forces.sole_normal[span], x[span]) / fz) if fz > 0.0 \
                else math.nan
            result[foot] = (forces.sole_horizontal[foot], fz, cop)
        return result

    def insole_forces(self) -> np.ndarray:
        """Return the six insole cell forces (N): left heel, 1st, 5th, right heel, 1st, 5th."""
        # One evaluation of the chain for the COP and the soles.
        x = self._sole_x_positions()
        reaction = self._ground_reaction(x)
        cells = []
        for foot in range(len(SIDES)):
            _, fz, cop = reaction[foot]
            if not fz > 0.0:
                cells += [0.0, 0.0, 0.0]
                continue
            # The COP along the sole from the heel pad; the insole bends between its cells.
            heel_x, ball_x = x[2 * foot], x[2 * foot + 1]
            along = HEEL_CONTACT_M + (cop - heel_x) / (ball_x - heel_x) * (
                self.body.ball_x_m - self.body.heel_x_m)
            fore = min(1.0, max(0.0, (along - HEEL_CELL_M) / (FORE_CELL_M - HEEL_CELL_M)))
            cells += [fz * (1.0 - fore), 0.5 * fz * fore, 0.5 * fz * fore]
        return np.array(cells)

    def hand_force(self) -> Tuple[float, float]:
        """Return the total force (x, z; N) the handles exert on the patient through the arms."""
        tether = self.forces.tether
        return (self.arm_force[0] + tether[0], self.arm_force[1] + tether[1])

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
        """Return the sagittal angular velocity of the pelvis and each side's segments (rad/s)."""
        rates = self.chain.link_rates(self.v)
        result = {'pelvis': float(rates[0])}
        for leg, side in enumerate(SIDES):
            for k, link in enumerate(('thigh', 'shank', 'foot')):
                result[f'{link}_{side}'] = float(rates[1 + 3 * leg + k])
        return result
