"""
PD plus gravity compensation for arm-free quiet standing (paper 003 section IV, equation (4)).

``u = -Kp e_a - Kv qdot_a + N_hat(q)`` on six active DOF of the 12-DOF closed-chain model, with
``e_a = q_a - q_a^d`` and ``N_hat = W^T N_t`` from Nakamura's method (equation (3)); the six
passive DOF get no torque. Paper 003's gains: Kp = 1000 I Nm/rad, Kv = 300 I Nm s/rad (section
V, after [20]); its equilibrium: upright, all angles zero. Equation (5) is the Lyapunov function.

``PdGravityLaw`` is the law on the model's state (the torque law section V simulates, ideal FES
as in the paper). ``PdGravityController`` is the contract's controller (docs/contracts.md):
``step(t_s, angles_rad, velocities_rad_s)`` takes the twelve DOF by joint name (the contract's
``ankle_*``, ``knee_*``, ``hip_*`` for dorsiflexion, knee flexion and hip flexion, plus
``ankle_inversion_*``, ``hip_abduction_*``, ``hip_rotation_*``; signs in
``fes_plant_sim.quiet_standing.model``) and returns the eight pulse widths and currents. Each
active DOF's torque goes, by its sign, to one muscle (``DEFAULT_DOF_MUSCLES``: e.g. knee
extension to the quadriceps), and the muscle's torque to a pulse width by inverting the stack's
muscle model (``fes_plant_sim.muscles``: smoothstep recruitment between threshold and
saturation, torque-angle factor; steady, isometric, fresh muscle), with the patient profile's
curves for the quadriceps, hamstrings and gluteals and config/controllers/quiet_standing.yaml's
for the muscles the profile does not have. A torque whose muscle has no channel in
``channel_muscles`` is not delivered; it is reported in ``unrealised_torque_nm``.

Paper 003's section V simulation with this law: ``./fes bench quiet_standing``
(fes_bringup.quiet_standing).
"""

from dataclasses import dataclass
import math
import pathlib
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

from fes_common.contract import ANY_DEVICE_MAX_CURRENT_MA, ANY_DEVICE_MAX_PULSE_WIDTH_US
from fes_common.contract import DEFAULT_CHANNEL_MUSCLES, NO_MUSCLE, NUM_CHANNELS, SIDES
from fes_control.controllers.factory import default_parameter_file, read_parameter_files
from fes_control.controllers.params import ControllerConfigError
from fes_plant_sim import muscles as muscle_model
from fes_plant_sim.quiet_standing import ClosedChain, nakamura, PAPER_TABLE_I
from fes_plant_sim.quiet_standing import QuietStandingModel
import numpy as np

# Paper 003 section V (gains from [20]).
PAPER_KP_NM_RAD = 1000.0
PAPER_KV_NM_S_RAD = 300.0
# Paper 003 section V simulates case VI of Table I.
CASE_VI: Tuple[str, ...] = PAPER_TABLE_I['VI']

# The node whose ros__parameters block config/controllers/quiet_standing.yaml holds.
CONFIG_NODE = 'quiet_standing_controller'


def _default_dof_muscles() -> Dict[str, Tuple[str, str]]:
    """(muscle for positive torque, muscle for negative torque) per DOF, NO_MUSCLE if none."""
    table = {}
    for side in SIDES:
        # Knee: flexion by the hamstrings, extension by the quadriceps (002 II.A).
        table[f'knee_{side}'] = (f'hamstrings_{side}', f'quadriceps_{side}')
        # Hip: extension by the gluteals (002); the hip flexors are not reachable by surface
        # electrodes.
        table[f'hip_{side}'] = (NO_MUSCLE, f'gluteal_{side}')
        # Ankle: dorsiflexion by tibialis anterior, plantarflexion by triceps surae (the
        # "ankle flexion torque" paper 003 section V measured under FES).
        table[f'ankle_{side}'] = (f'tibialis_anterior_{side}', f'triceps_surae_{side}')
        # Hip abduction by gluteus medius; the adductors are not stimulated.
        table[f'hip_abduction_{side}'] = (f'gluteus_medius_{side}', NO_MUSCLE)
        table[f'ankle_inversion_{side}'] = (NO_MUSCLE, NO_MUSCLE)
        table[f'hip_rotation_{side}'] = (NO_MUSCLE, NO_MUSCLE)
    return table


DEFAULT_DOF_MUSCLES: Dict[str, Tuple[str, str]] = _default_dof_muscles()


@dataclass(frozen=True)
class Recruitment:
    """
    One muscle's steady isometric torque under FES, as the plant's muscle model computes it.

    ``fes_plant_sim.muscles``: torque = max_torque * recruitment(pulse width * current /
    reference current; smoothstep between threshold and saturation) * torque_angle(angle), for a
    fresh muscle at the profile's reference frequency, without velocity effects. Muscles the
    muscle model does not have get no torque-angle factor (``optimal_angle_rad`` None).
    """

    threshold_pw_us: float
    saturation_pw_us: float
    max_torque_nm: float
    reference_current_ma: float = 110.0
    optimal_angle_rad: Optional[float] = None
    angle_width_rad: float = 1.0

    def __post_init__(self) -> None:
        values = (self.threshold_pw_us, self.saturation_pw_us, self.max_torque_nm,
                  self.reference_current_ma, self.angle_width_rad)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f'recruitment values must be finite, got {values}')
        ceiling = ANY_DEVICE_MAX_PULSE_WIDTH_US
        if not 0.0 <= self.threshold_pw_us < self.saturation_pw_us <= ceiling:
            raise ValueError('need 0 <= threshold_pw_us < saturation_pw_us <= '
                             f'{ANY_DEVICE_MAX_PULSE_WIDTH_US}, got {values[:2]}')
        if min(self.max_torque_nm, self.reference_current_ma, self.angle_width_rad) <= 0.0:
            raise ValueError('max_torque_nm, reference_current_ma and angle_width_rad must be '
                             f'> 0, got {values[2:]}')

    def torque_nm(self, pulse_width_us: float, current_ma: float, angle_rad: float = 0.0) -> float:
        """Return the torque of a pulse width at a current and joint angle (the forward model)."""
        recruited = float(muscle_model.recruitment(
            pulse_width_us, current_ma, self.threshold_pw_us, self.saturation_pw_us,
            self.reference_current_ma))
        return self.max_torque_nm * recruited * self.angle_factor(angle_rad)

    def angle_factor(self, angle_rad: float) -> float:
        """Return the torque-angle factor at ``angle_rad`` (1 without an optimal angle)."""
        if self.optimal_angle_rad is None:
            return 1.0
        return float(muscle_model.torque_angle(angle_rad, self.optimal_angle_rad,
                                               self.angle_width_rad))

    def pulse_width_us(self, torque_nm: float, current_ma: float,
                       angle_rad: float = 0.0) -> float:
        """
        Return the pulse width giving ``torque_nm`` (0, off, for no torque or no current).

        Above what the muscle can give at this angle, the saturation pulse width (clamped to
        the device's 500 us). Bisection on the forward model, which is monotonic in the pulse
        width, so a change of the model's curve shape needs no change here.
        """
        if not (torque_nm > 0.0 and current_ma > 0.0):
            return 0.0
        scale = self.reference_current_ma / current_ma
        low = self.threshold_pw_us * scale
        high = min(self.saturation_pw_us * scale, ANY_DEVICE_MAX_PULSE_WIDTH_US)
        if low >= high or torque_nm >= self.torque_nm(high, current_ma, angle_rad):
            return high
        for _ in range(60):
            middle = 0.5 * (low + high)
            if self.torque_nm(middle, current_ma, angle_rad) < torque_nm:
                low = middle
            else:
                high = middle
        return 0.5 * (low + high)


class PdGravityLaw:
    """
    Equation (4) on the 12-DOF state, in the model's tree order.

    ``q_desired`` (tree order) is the equilibrium, upright by default. Raises
    ``nakamura.SingularPassiveJacobian`` at construction when the active set cannot hold
    ``q_desired`` (J_p singular there), so a bad ``active_dof`` fails at start.
    """

    def __init__(self, chain: ClosedChain, active_dof: Sequence[str] = CASE_VI,
                 kp_nm_rad: float = PAPER_KP_NM_RAD, kv_nm_s_rad: float = PAPER_KV_NM_S_RAD,
                 q_desired: Optional[np.ndarray] = None) -> None:
        for name, value in (('kp_nm_rad', kp_nm_rad), ('kv_nm_s_rad', kv_nm_s_rad)):
            if not (math.isfinite(value) and value > 0.0):
                raise ControllerConfigError(name, f'must be a positive finite gain, got {value!r}')
        self.chain = chain
        self.split = nakamura.split(chain, active_dof)
        self.active = list(self.split.active)
        self.kp = float(kp_nm_rad)
        self.kv = float(kv_nm_s_rad)
        self.q_desired = (chain.standing.q_upright.copy() if q_desired is None
                          else np.array(q_desired, dtype=float))
        nakamura.w_matrix(chain, self.q_desired, self.split)

    def active_torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return u (six torques, Nm, in ``split.active_names`` order)."""
        error = q[self.active] - self.q_desired[self.active]
        return -self.kp * error - self.kv * v[self.active] + \
            nakamura.reduced_gravity(self.chain, q, self.split)

    def __call__(self, t_s: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return the 12 joint torques (tree order): u on the active DOF, zero on the passive."""
        tau = np.zeros(self.chain.nv)
        tau[self.active] = self.active_torques(q, v)
        return tau

    def lyapunov(self, q: np.ndarray, v: np.ndarray) -> float:
        """Return V = 1/2 qdot_a^T M_hat qdot_a + 1/2 e_a^T Kp e_a (equation (5))."""
        qdot_a = v[self.active]
        error = q[self.active] - self.q_desired[self.active]
        m_hat = nakamura.reduced_mass(self.chain, q, self.split)
        return float(0.5 * qdot_a @ m_hat @ qdot_a + 0.5 * self.kp * error @ error)


class PdGravityController:
    """
    The contract's controller around ``PdGravityLaw``: joint names in, 8 channels out.

    After each step ``torques_nm`` holds the six demanded torques, ``delivered_torque_nm`` what
    the muscle model says the commanded pulses give (saturation, torque-angle factor), and
    ``unrealised_torque_nm`` the demands with no channel.

    A sample with a NaN or infinite angle or velocity, or a posture where J_p is singular,
    does not change the output: the previous command is held (stopping stimulation would drop
    a standing patient) and the event is counted in ``rejected_samples`` /
    ``singular_samples``. Missing joint names are a wiring error and raise ``KeyError``.
    """

    name = 'pd_gravity'

    def __init__(self, law: PdGravityLaw, recruitment: Mapping[str, Recruitment],
                 channel_muscles: Sequence[str] = DEFAULT_CHANNEL_MUSCLES,
                 current_ma: Sequence[float] = (110.0,) * NUM_CHANNELS,
                 dof_muscles: Mapping[str, Tuple[str, str]] = DEFAULT_DOF_MUSCLES) -> None:
        self.law = law
        self.standing = law.chain.standing
        self.channel_of = _channel_index(channel_muscles)
        self.current_ma = _currents(current_ma)
        self.dof_muscles = {name: tuple(dof_muscles[name]) for name in law.split.active_names}
        needed = {m for pair in self.dof_muscles.values() for m in pair
                  if m != NO_MUSCLE and m in self.channel_of}
        missing = sorted(needed - set(recruitment))
        if missing:
            raise ControllerConfigError('recruitment', f'no recruitment curve for {missing}')
        self.recruitment = dict(recruitment)
        self.rejected_samples = 0
        self.singular_samples = 0
        self.reset()

    def reset(self) -> None:
        """Forget the last output (all channels off) and the last torques."""
        self._output = (np.zeros(NUM_CHANNELS), np.zeros(NUM_CHANNELS))
        self.torques_nm = np.zeros(len(self.law.active))
        self.unrealised_torque_nm: Dict[str, float] = {}
        self.delivered_torque_nm: Dict[str, float] = {}

    def step(self, t_s: float, angles_rad: Mapping[str, float],
             velocities_rad_s: Mapping[str, float]) -> Tuple[np.ndarray, np.ndarray]:
        """Return (pulse_width_us[8], current_ma[8]) for the 12-DOF state at ``t_s``."""
        q = self.standing.from_mapping(angles_rad)
        v = self.standing.from_mapping(velocities_rad_s)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            self.rejected_samples += 1
            return self._copy_output()
        try:
            torques = self.law.active_torques(q, v)
        except nakamura.SingularPassiveJacobian:
            self.singular_samples += 1
            return self._copy_output()
        self.torques_nm = torques
        pulse_width = np.zeros(NUM_CHANNELS)
        current = np.zeros(NUM_CHANNELS)
        unrealised, delivered = {}, {}
        for name, torque in zip(self.law.split.active_names, torques):
            muscle = self.dof_muscles[name][0 if torque > 0.0 else 1]
            channel = self.channel_of.get(muscle)
            delivered[name] = 0.0
            if channel is None:
                if torque != 0.0:
                    unrealised[name] = float(torque)
                continue
            # The muscle's torque-angle factor reads the angle of the DOF it drives.
            angle = float(angles_rad[name])
            curve = self.recruitment[muscle]
            width = curve.pulse_width_us(abs(float(torque)), self.current_ma[channel], angle)
            pulse_width[channel] = width
            current[channel] = self.current_ma[channel] if width > 0.0 else 0.0
            delivered[name] = math.copysign(curve.torque_nm(width, current[channel], angle),
                                            torque)
        self.unrealised_torque_nm = unrealised
        self.delivered_torque_nm = delivered
        self._output = (pulse_width, current)
        return self._copy_output()

    def _copy_output(self) -> Tuple[np.ndarray, np.ndarray]:
        return self._output[0].copy(), self._output[1].copy()


def _channel_index(channel_muscles: Sequence[str]) -> Dict[str, int]:
    entries = list(channel_muscles)
    if len(entries) != NUM_CHANNELS:
        raise ControllerConfigError('channel_muscles',
                                    f'expected {NUM_CHANNELS} entries, got {len(entries)}')
    index: Dict[str, int] = {}
    for channel, muscle in enumerate(entries):
        if muscle == NO_MUSCLE:
            continue
        if muscle in index:
            raise ControllerConfigError('channel_muscles', f'{muscle!r} appears twice')
        index[muscle] = channel
    return index


def _currents(current_ma: Sequence[float]) -> np.ndarray:
    values = np.array(list(current_ma), dtype=float)
    if values.shape != (NUM_CHANNELS,):
        raise ControllerConfigError('current_ma', f'expected {NUM_CHANNELS} values')
    if not np.all(np.isfinite(values)) or np.any(values < 0.0) or \
            np.any(values > ANY_DEVICE_MAX_CURRENT_MA):
        raise ControllerConfigError('current_ma',
                                    f'each must be in [0, {ANY_DEVICE_MAX_CURRENT_MA}] mA')
    return values


def controller_from_config(config: Mapping[str, object]) -> PdGravityController:
    """
    Build the controller from a flat, dotted parameter mapping (``load_config``).

    Keys: ``active_dof`` (six names), ``kp_nm_rad``, ``kv_nm_s_rad``, ``mass_kg``,
    ``height_m``, ``channel_muscles`` (eight), ``current_ma`` (eight), ``patient_profile``
    (a name in config/patients/ whose quadriceps, hamstrings and gluteal curves are used) and
    ``recruitment.<muscle>.{threshold_pw_us, saturation_pw_us, max_torque_nm}`` for others.
    """
    from fes_plant_sim import patient

    def get(name: str, default: object) -> Any:
        return config.get(name, default)

    try:
        standing = QuietStandingModel(float(get('mass_kg', 66.7)), float(get('height_m', 1.72)))
    except ValueError as error:
        raise ControllerConfigError('mass_kg/height_m', str(error)) from None
    active = list(get('active_dof', CASE_VI))
    try:
        law = PdGravityLaw(ClosedChain(standing), active, float(get('kp_nm_rad', PAPER_KP_NM_RAD)),
                           float(get('kv_nm_s_rad', PAPER_KV_NM_S_RAD)))
    except (KeyError, nakamura.SingularPassiveJacobian) as error:
        raise ControllerConfigError('active_dof', str(error)) from None
    except ValueError as error:
        raise ControllerConfigError('active_dof', str(error)) from None
    curves: Dict[str, Recruitment] = {}
    profile_name = get('patient_profile', '')
    if profile_name:
        try:
            profile = patient.load_named(str(profile_name))
        except (OSError, ValueError, KeyError) as error:
            raise ControllerConfigError('patient_profile', str(error)) from None
        for muscle, params in profile.muscles.items():
            group = muscle.rsplit('_', 1)[0]
            curves[muscle] = Recruitment(params.threshold_pw_us, params.saturation_pw_us,
                                         params.max_torque_nm, profile.reference_current_ma,
                                         muscle_model.OPTIMAL_ANGLE_RAD[group],
                                         params.angle_width_rad)
    table: Dict[str, Dict[str, Any]] = {}
    for key, value in config.items():
        group, _, rest = key.partition('.')
        muscle, _, field = rest.partition('.')
        if group == 'recruitment':
            if not muscle or not field:
                raise ControllerConfigError(key, 'expected recruitment.<muscle>.<field>')
            table.setdefault(muscle, {})[field] = value
    for muscle, fields in table.items():
        try:
            curves[str(muscle)] = Recruitment(float(fields['threshold_pw_us']),
                                              float(fields['saturation_pw_us']),
                                              float(fields['max_torque_nm']),
                                              float(fields.get('reference_current_ma', 110.0)))
        except (KeyError, TypeError, ValueError) as error:
            raise ControllerConfigError(f'recruitment.{muscle}', str(error)) from None
    return PdGravityController(law, curves,
                               list(get('channel_muscles', DEFAULT_CHANNEL_MUSCLES)),
                               list(get('current_ma', (110.0,) * NUM_CHANNELS)))


def load_config(path: Optional[pathlib.Path] = None) -> Dict[str, object]:
    """Return the flat parameters of the quiet-standing controller's file (default: installed)."""
    path = default_parameter_file('quiet_standing.yaml') if path is None else pathlib.Path(path)
    values = read_parameter_files([path], CONFIG_NODE)
    if not values:
        raise ControllerConfigError(str(path), f'no {CONFIG_NODE}: ros__parameters: section')
    return values
