"""
Patient profiles: the YAML files of config/patients/ as validated, immutable objects.

A profile gives the body (height, mass, sex, segment lengths), the environment (seat, handles),
the muscle groups per side, the passive joint moments, the knee flexor spasticity and the
voluntary arm-effort model. The loader is pure (no ROS) and fails with the offending key's
dotted path, so a bad file is caught at start.
"""

from dataclasses import dataclass, fields, replace
import math
import pathlib
from typing import Any, Dict, Mapping, Tuple, Union

from fes_common.config import config_path, ConfigNotFound
from fes_common.contract import JOINTS, MUSCLES, SIDES
from fes_common.parameter_files import load_yaml
import yaml

PASSIVE_JOINTS = JOINTS
# Passive moments of the pelvis and neck, given as plain stiffness and damping.
PASSIVE_EXTRAS = ('neck_stiffness_nm_rad', 'neck_damping_nm_s_rad',
                  'obliquity_stiffness_nm_rad', 'obliquity_damping_nm_s_rad')


class ProfileError(ValueError):
    """A patient profile that is missing a key or holds a bad value (message names the key)."""


@dataclass(frozen=True)
class Segments:
    """Segment lengths (m); the chain ankle-knee-hip-shoulder-vertex stacks to the height."""

    ankle_height_m: float
    shank_m: float
    thigh_m: float
    trunk_m: float
    head_neck_m: float
    foot_length_m: float
    upper_arm_m: float
    forearm_m: float
    hip_joint_width_m: float    # between the hip joint centres


@dataclass(frozen=True)
class Environment:
    """Seat and handles, in the world frame (x forward from the ankle axis, z up from ground)."""

    handle_forward_m: float
    handle_height_m: float
    seat_height_m: float
    seat_front_m: float
    seat_stiffness_n_m: float   # per thigh
    seat_damping_s_m: float     # Hunt-Crossley factor: force k d (1 + c v_in)
    ground_friction: float      # Coulomb coefficient of the soles on the floor


@dataclass(frozen=True)
class Muscle:
    """One muscle group of one side: recruitment, strength and dynamics."""

    threshold_pw_us: float
    saturation_pw_us: float
    max_torque_nm: float
    activation_time_s: float
    deactivation_time_s: float
    fatigue_time_s: float
    recovery_time_s: float
    min_fitness: float
    max_velocity_rad_s: float
    angle_width_rad: float
    frequency_half_hz: float
    reference_frequency_hz: float


@dataclass(frozen=True)
class PassiveJoint:
    """Double-exponential elastic moment at the ends of a joint's range, plus damping."""

    low_rad: float
    high_rad: float
    k_low_nm: float
    k_high_nm: float
    slope_per_rad: float
    damping_nm_s_rad: float


@dataclass(frozen=True)
class Spasticity:
    """Velocity-dependent knee flexor spasticity of one side."""

    gain: float
    velocity_threshold_rad_s: float
    time_constant_s: float


@dataclass(frozen=True)
class ArmEffort:
    """The patient's voluntary arm support on the handles."""

    share_mean: float
    share_sd: float
    share_max: float
    reaction_gain_s_rad: float
    comfort_velocity_rad_s: float
    reaction_time_s: float
    horizontal_stiffness_n_m: float
    horizontal_damping_n_s_m: float
    horizontal_max_n: float
    trunk_stiffness_nm_rad: float
    trunk_damping_nm_s_rad: float
    trunk_max_nm: float


@dataclass(frozen=True)
class Profile:
    """A whole patient profile."""

    name: str
    source: str
    sex: str
    height_m: float
    mass_kg: float
    segments: Segments
    environment: Environment
    reference_current_ma: float
    muscles: Mapping[str, Muscle]
    passive: Mapping[str, PassiveJoint]
    neck_stiffness_nm_rad: float
    neck_damping_nm_s_rad: float
    obliquity_stiffness_nm_rad: float    # pelvic obliquity (lumbar spine, hip ab/adductors)
    obliquity_damping_nm_s_rad: float
    spasticity: Mapping[str, Spasticity]   # per side
    arm_effort: ArmEffort

    def with_changes(self, **changes: Any) -> 'Profile':
        """Return a copy with some top-level fields replaced (for varied batch trials)."""
        return replace(self, **changes)


# Keys that may be zero (everything else numeric must be strictly positive, except the signed
# positions and angles listed here).
_MAY_BE_ZERO = {'share_sd', 'gain', 'k_low_nm', 'k_high_nm', 'damping_nm_s_rad',
                'reaction_gain_s_rad', 'share_mean'}
_SIGNED = {'seat_front_m', 'low_rad', 'high_rad', 'handle_forward_m'}
_FRACTIONS = {'min_fitness', 'share_mean', 'share_sd', 'share_max', 'gain'}


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f'{where}: expected a number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise ProfileError(f'{where}: must be finite, got {value!r}')
    key = where.rsplit('.', 1)[-1]
    if key in _SIGNED:
        return number
    if key in _MAY_BE_ZERO:
        if number < 0.0:
            raise ProfileError(f'{where}: must be >= 0, got {number}')
    elif number <= 0.0:
        raise ProfileError(f'{where}: must be > 0, got {number}')
    if key in _FRACTIONS and number > 1.0:
        raise ProfileError(f'{where}: must be a fraction in [0, 1], got {number}')
    return number


def _section(where: str, data: Any) -> Dict[str, Any]:
    if not isinstance(data, dict):
        raise ProfileError(f'{where}: expected a mapping, got {type(data).__name__}')
    return data


def _build(cls: type, where: str, data: Mapping[str, Any]) -> Any:
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ProfileError(f'{where}: unknown key(s) {unknown}; expected {names}')
    missing = [n for n in names if n not in data]
    if missing:
        raise ProfileError(f'{where}: missing key(s) {missing}')
    return cls(**{n: _number(f'{where}.{n}', data[n]) for n in names})


def _muscles(data: Dict[str, Any]) -> Dict[str, Muscle]:
    table = _section('muscles', data.get('muscles'))
    shared = _section('muscle_dynamics', data.get('muscle_dynamics'))
    unknown = sorted(set(table) - set(MUSCLES))
    if unknown:
        raise ProfileError(f'muscles: unknown muscle(s) {unknown}; expected {list(MUSCLES)}')
    result = {}
    for name in MUSCLES:
        if name not in table:
            raise ProfileError(f'muscles: missing muscle {name!r}')
        merged = dict(shared)
        merged.update(_section(f'muscles.{name}', table[name]))
        muscle = _build(Muscle, f'muscles.{name}', merged)
        if muscle.saturation_pw_us <= muscle.threshold_pw_us:
            raise ProfileError(f'muscles.{name}.saturation_pw_us: must exceed threshold_pw_us '
                               f'({muscle.saturation_pw_us} <= {muscle.threshold_pw_us})')
        result[name] = muscle
    return result


def _passive(data: Dict[str, Any]) -> Tuple[Dict[str, PassiveJoint], Dict[str, float]]:
    table = dict(_section('passive', data.get('passive')))
    extras = {k: _number(f'passive.{k}', table.pop(k, None)) for k in PASSIVE_EXTRAS}
    joints = {}
    for joint in PASSIVE_JOINTS:
        if joint not in table:
            raise ProfileError(f'passive: missing joint {joint!r}')
        spec = _build(PassiveJoint, f'passive.{joint}', _section(f'passive.{joint}', table[joint]))
        if spec.high_rad <= spec.low_rad:
            raise ProfileError(f'passive.{joint}: high_rad must exceed low_rad')
        joints[joint] = spec
    unknown = sorted(set(table) - set(PASSIVE_JOINTS))
    if unknown:
        raise ProfileError(f'passive: unknown key(s) {unknown}')
    return joints, extras


def _per_side(cls: type, where: str, data: Any) -> Dict[str, Any]:
    table = _section(where, data)
    unknown = sorted(set(table) - set(SIDES))
    if unknown:
        raise ProfileError(f'{where}: unknown key(s) {unknown}; expected {list(SIDES)}')
    result = {}
    for side in SIDES:
        if side not in table:
            raise ProfileError(f'{where}: missing side {side!r}')
        result[side] = _build(cls, f'{where}.{side}', _section(f'{where}.{side}', table[side]))
    return result


def profile_from_dict(data: object) -> Profile:
    """Validate a parsed profile mapping and build the Profile (ProfileError names the key)."""
    data = _section('profile', data)
    for key in ('name', 'source', 'sex'):
        if not isinstance(data.get(key), str) or not data.get(key):
            raise ProfileError(f'{key}: expected a non-empty string, got {data.get(key)!r}')
    if data['sex'] not in ('male', 'female'):
        raise ProfileError(f"sex: expected 'male' or 'female', got {data['sex']!r}")
    segments = _build(Segments, 'segments', _section('segments', data.get('segments')))
    height = _number('height_m', data.get('height_m'))
    stacked = (segments.ankle_height_m + segments.shank_m + segments.thigh_m + segments.trunk_m
               + segments.head_neck_m)
    if abs(stacked - height) > 0.01:
        raise ProfileError(f'segments: ankle_height+shank+thigh+trunk+head_neck = {stacked:.3f} m '
                           f'differs from height_m = {height:.3f} m by more than 1 cm')
    stimulation = _section('stimulation', data.get('stimulation'))
    joints, extras = _passive(data)
    return Profile(
        name=data['name'], source=data['source'], sex=data['sex'], height_m=height,
        mass_kg=_number('mass_kg', data.get('mass_kg')), segments=segments,
        environment=_build(Environment, 'environment',
                           _section('environment', data.get('environment'))),
        reference_current_ma=_number('stimulation.reference_current_ma',
                                     stimulation.get('reference_current_ma')),
        muscles=_muscles(data), passive=joints, **extras,
        spasticity=_per_side(Spasticity, 'spasticity', data.get('spasticity')),
        arm_effort=_build(ArmEffort, 'arm_effort', _section('arm_effort',
                                                            data.get('arm_effort'))))


def load_profile(path: Union[str, pathlib.Path]) -> Profile:
    """Read and validate a profile YAML file; errors name the file and the key."""
    path = pathlib.Path(path)
    try:
        data = load_yaml(path.read_text())
    except OSError as error:
        raise ProfileError(f'{path}: cannot read ({error.strerror})') from None
    except yaml.YAMLError as error:
        raise ProfileError(f'{path}: not valid YAML ({error})') from None
    try:
        return profile_from_dict(data)
    except ProfileError as error:
        raise ProfileError(f'{path}: {error}') from None


def profiles_dir() -> pathlib.Path:
    """Return the installed config/patients (fes_common.config)."""
    try:
        return config_path('fes_plant_sim', 'patients')
    except ConfigNotFound as error:
        raise ProfileError(str(error)) from None


def load_named(spec: Union[str, pathlib.Path]) -> Profile:
    """
    Load a profile given as a name in config/patients or as a path to a YAML file.

    The one resolver of patient names: anything with a directory part or a .yaml suffix is a
    path; anything else is a name, and an unknown name is an error that lists the known ones.
    """
    text = str(spec)
    if pathlib.Path(text).suffix in ('.yaml', '.yml') or '/' in text:
        return load_profile(text)
    path = profiles_dir() / f'{text}.yaml'
    if not path.is_file():
        raise ProfileError(f"no patient profile named '{text}' in {profiles_dir()} (known: "
                           f"{', '.join(available_profiles())}; or give a path to a YAML file)")
    return load_profile(path)


def available_profiles() -> Tuple[str, ...]:
    """Return the names of the profiles in config/patients/."""
    return tuple(sorted(p.stem for p in profiles_dir().glob('*.yaml')))
