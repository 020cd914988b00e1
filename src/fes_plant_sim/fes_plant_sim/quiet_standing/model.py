"""
Build the 12-DOF closed-chain Pinocchio model of quiet standing of paper 003 (section II, Fig. 1).

Two 6-DOF legs (ankle inversion/eversion and dorsi/plantarflexion, knee flexion/extension, hip
abduction/adduction, flexion/extension and rotation) close a chain through the head-arms-trunk
(HAT). Pinocchio holds it as one serial tree rooted at the left foot (leg A of the paper, welded
to the ground): left ankle, knee, hip, the HAT, then the right hip, knee and ankle down to the
right foot (leg B), whose placement is held by a 6-D loop-closure constraint (``closed_chain``).

Coordinates are anatomical angles, whatever the direction a joint is crossed in the tree: the
rotation of the distal segment relative to the proximal one, positive for dorsiflexion,
inversion, knee flexion, hip flexion, abduction and internal rotation (the contract's signs for
``ankle_*``, ``knee_*`` and ``hip_*``, docs/contracts.md). A joint crossed from distal to
proximal (the left leg) turns about the negated axis, and a multi-axis joint (ankle, hip) is
crossed in the reverse order, so ``q`` means the same on both legs. World frame: x forward,
y to the left, z up; all angles zero is upright standing, paper 003's equilibrium (section V).

Inertial parameters (paper 003 section V: 66.7 kg, 1.72 m, "the anthropometric table [23]",
Winter): mass fractions, COM positions and the transverse radii of gyration from Winter Table 4.1
and segment lengths from the Drillis-Contini proportions, both in ``fes_plant_sim.anthropometry``.
Winter gives no long-axis radius; the long-axis moments use de Leva (1996) Table 4 (male). The
feet are massless in the tree root (welded) and carry Winter's foot parameters on the right.
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from fes_plant_sim import anthropometry as anth
import numpy as np
import pinocchio as pin

# Paper 003 section V: the simulated subject.
PAPER_MASS_KG = 66.7
PAPER_HEIGHT_M = 1.72

LEGS = ('left', 'right')  # paper 003 leg A (q1..q6) is the left leg, leg B (p1..p6) the right
KINDS = ('ankle_inversion', 'ankle', 'knee', 'hip_abduction', 'hip', 'hip_rotation')
_PAPER_PREFIX = {'left': 'q', 'right': 'p'}

# Anatomical ranges of motion (deg), (lower, upper) in the signs above. Paper 003 takes the
# ranges from Norkin and White [26] without listing them; these are the usual goniometric norms
# of that reference (dorsiflexion 20, plantarflexion 50, inversion 35, eversion 15, knee
# flexion 135 with extension stopping at 0 as in paper 003 section V, hip flexion 120,
# extension 30, abduction 45, adduction 30, internal and external rotation 45).
RANGE_OF_MOTION_DEG: Dict[str, Tuple[float, float]] = {
    'ankle_inversion': (-15.0, 35.0),
    'ankle': (-50.0, 20.0),
    'knee': (0.0, 135.0),
    'hip_abduction': (-30.0, 45.0),
    'hip': (-30.0, 120.0),
    'hip_rotation': (-45.0, 45.0),
}

# Positive anatomical axis of each DOF (distal relative to proximal, x fwd, y left, z up).
_X = np.array([1.0, 0.0, 0.0])
_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])
_AXES = {
    ('left', 'ankle_inversion'): -_X, ('right', 'ankle_inversion'): _X,
    ('left', 'ankle'): -_Y, ('right', 'ankle'): -_Y,
    ('left', 'knee'): _Y, ('right', 'knee'): _Y,
    ('left', 'hip_abduction'): _X, ('right', 'hip_abduction'): -_X,
    ('left', 'hip'): -_Y, ('right', 'hip'): -_Y,
    ('left', 'hip_rotation'): -_Z, ('right', 'hip_rotation'): _Z,
}


@dataclass(frozen=True)
class Dof:
    """One degree of freedom: joint name, paper 003 symbol, leg, kind and range of motion."""

    name: str
    paper: str
    leg: str
    kind: str
    lower_rad: float
    upper_rad: float


def _make_dofs() -> Tuple[Dof, ...]:
    dofs = []
    for leg in LEGS:
        for number, kind in enumerate(KINDS, start=1):
            lower, upper = RANGE_OF_MOTION_DEG[kind]
            dofs.append(Dof(f'{kind}_{leg}', f'{_PAPER_PREFIX[leg]}{number}', leg, kind,
                            math.radians(lower), math.radians(upper)))
    return tuple(dofs)


# The 12 DOF in paper 003's order q1..q6 (leg A = left), p1..p6 (leg B = right).
PAPER_DOFS: Tuple[Dof, ...] = _make_dofs()
DOF_NAMES: Tuple[str, ...] = tuple(d.name for d in PAPER_DOFS)


@dataclass(frozen=True)
class Geometry:
    """Segment lengths (m) and the lateral distance between the hip joint centres."""

    ankle_height: float
    shank: float
    thigh: float
    hat: float
    foot: float
    hip_width: float


def geometry_from_height(height_m: float) -> Geometry:
    """Return the segment lengths from standing height (Drillis-Contini, Winter Fig. 4.1)."""
    def length(name: str) -> float:
        return anth.segment_length_from_height(name, height_m)
    # The HAT segment of Winter's table runs from the greater trochanter to the glenohumeral
    # joint, the 'trunk' proportion. The feet are placed under the hips (upright stance).
    return Geometry(length('ankle_height'), length('shank'), length('thigh'), length('trunk'),
                    length('foot'), length('hip_width'))


def _long_segment_inertia(segment: str, de_leva_segment: str, mass_kg: float,
                          length_m: float) -> Tuple[float, float, np.ndarray]:
    """Return (mass, COM distance from proximal end, 3x3 COM inertia with z the long axis)."""
    mass = anth.segment_mass(segment, mass_kg)
    com = anth.segment_com(segment, length_m)
    transverse = anth.segment_inertia(segment, mass_kg, length_m)
    row = anth.DE_LEVA['male'][de_leva_segment]
    longitudinal = mass * (row.longitudinal * length_m) ** 2
    return mass, com, np.diag([transverse, transverse, longitudinal])


class QuietStandingModel:
    """
    Hold the Pinocchio model of paper 003's closed chain and its index maps.

    ``geometry`` overrides the lengths from height (a measured patient).

    ``q`` and ``v`` everywhere in this subpackage are in Pinocchio's order (the tree order);
    ``paper_index`` maps paper order (``PAPER_DOFS``) to it, ``index(name)`` one joint name.
    """

    def __init__(self, mass_kg: float = PAPER_MASS_KG, height_m: float = PAPER_HEIGHT_M,
                 geometry: Optional[Geometry] = None):
        for label, value in (('mass_kg', mass_kg), ('height_m', height_m)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{label} must be a positive finite number, got {value!r}')
        self.mass_kg = float(mass_kg)
        self.height_m = float(height_m)
        self.geometry = geometry_from_height(height_m) if geometry is None else geometry
        for label, value in vars(self.geometry).items():
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'geometry.{label} must be a positive finite length, '
                                 f'got {value!r}')
        self.model = self._build()
        self.data = self.model.createData()
        self.nv = self.model.nv
        names = list(self.model.names)[1:]
        self._tree_index = {name: names.index(name) for name in DOF_NAMES}
        self.paper_index = np.array([self._tree_index[n] for n in DOF_NAMES], dtype=int)
        self.foot_frame = self.model.getFrameId('foot_right')
        self.hat_com_frame = self.model.getFrameId('hat_com')
        self.q_upright = np.zeros(self.nv)
        pin.framesForwardKinematics(self.model, self.data, self.q_upright)
        self.foot_reference = pin.SE3(self.data.oMf[self.foot_frame])
        self.lower = np.empty(self.nv)
        self.upper = np.empty(self.nv)
        for dof in PAPER_DOFS:
            self.lower[self.index(dof.name)] = dof.lower_rad
            self.upper[self.index(dof.name)] = dof.upper_rad

    def index(self, name: str) -> int:
        """Return the tree index of a joint name (``DOF_NAMES``)."""
        try:
            return self._tree_index[name]
        except KeyError:
            raise KeyError(f'unknown quiet-standing DOF {name!r}; known: {list(DOF_NAMES)}') \
                from None

    def indices(self, names: Sequence[str]) -> List[int]:
        """Return the tree indices of several joint names."""
        return [self.index(n) for n in names]

    def _build(self) -> pin.Model:
        g = self.geometry
        m = self.mass_kg
        model = pin.Model()
        model.name = 'quiet_standing_003'
        half = 0.5 * g.hip_width
        thigh = _long_segment_inertia('thigh', 'thigh', m, g.thigh)
        shank = _long_segment_inertia('shank', 'shank', m, g.shank)

        def add(parent: int, leg: str, kind: str, reverse: bool, offset: np.ndarray) -> int:
            axis = _AXES[(leg, kind)] * (-1.0 if reverse else 1.0)
            joint = pin.JointModelRevoluteUnaligned(axis)
            return model.addJoint(parent, joint, pin.SE3(np.eye(3), offset), f'{kind}_{leg}')

        def body(joint: int, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
            model.appendBodyToJoint(joint, pin.Inertia(mass, com, inertia), pin.SE3.Identity())

        zero = np.zeros(3)
        # Leg A (left), from the welded foot up: ankle (inversion then dorsiflexion axes,
        # crossed in reverse), shank, knee, thigh, hip (rotation, abduction, flexion).
        j = add(0, 'left', 'ankle_inversion', True, np.array([0.0, half, g.ankle_height]))
        j = add(j, 'left', 'ankle', True, zero)
        body(j, shank[0], np.array([0.0, 0.0, g.shank - shank[1]]), shank[2])
        j = add(j, 'left', 'knee', True, np.array([0.0, 0.0, g.shank]))
        body(j, thigh[0], np.array([0.0, 0.0, g.thigh - thigh[1]]), thigh[2])
        j = add(j, 'left', 'hip_rotation', True, np.array([0.0, 0.0, g.thigh]))
        j = add(j, 'left', 'hip_abduction', True, zero)
        j = add(j, 'left', 'hip', True, zero)
        # The HAT (Winter 'hat' row: greater trochanter to glenohumeral joint), centred
        # between the hips; de Leva's trunk long-axis radius for the vertical moment.
        hat_mass = anth.segment_mass('hat', m)
        hat_com = np.array([0.0, -half, anth.segment_com('hat', g.hat)])
        hat_t = anth.segment_inertia('hat', m, g.hat)
        hat_l = hat_mass * (anth.DE_LEVA['male']['trunk'].longitudinal * g.hat) ** 2
        body(j, hat_mass, hat_com, np.diag([hat_t, hat_t, hat_l]))
        model.addFrame(pin.Frame('hat_com', j, pin.SE3(np.eye(3), hat_com),
                                 pin.FrameType.OP_FRAME))
        # Leg B (right), from the HAT down: hip (flexion, abduction, rotation), thigh, knee,
        # shank, ankle (dorsiflexion, inversion), foot.
        j = add(j, 'right', 'hip', False, np.array([0.0, -2.0 * half, 0.0]))
        j = add(j, 'right', 'hip_abduction', False, zero)
        j = add(j, 'right', 'hip_rotation', False, zero)
        body(j, thigh[0], np.array([0.0, 0.0, -thigh[1]]), thigh[2])
        j = add(j, 'right', 'knee', False, np.array([0.0, 0.0, -g.thigh]))
        body(j, shank[0], np.array([0.0, 0.0, -shank[1]]), shank[2])
        j = add(j, 'right', 'ankle', False, np.array([0.0, 0.0, -g.shank]))
        j = add(j, 'right', 'ankle_inversion', False, zero)
        # Winter's foot: malleolus to the second metatarsal head, COM half-way.
        foot_mass = anth.segment_mass('foot', m)
        forward = math.sqrt(max(g.foot ** 2 - g.ankle_height ** 2, 0.0))
        foot_com = 0.5 * np.array([forward, 0.0, -g.ankle_height])
        foot_i = anth.segment_inertia('foot', m, g.foot)
        body(j, foot_mass, foot_com, foot_i * np.eye(3))
        model.addFrame(pin.Frame('foot_right', j, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
        return model

    def paper_vector(self, tree_vector: np.ndarray) -> np.ndarray:
        """Return a tree-ordered 12-vector in paper order (q1..q6, p1..p6)."""
        return np.asarray(tree_vector)[self.paper_index]

    def tree_vector(self, paper_vector: Sequence[float]) -> np.ndarray:
        """Return a paper-ordered 12-vector in tree order."""
        out = np.empty(self.nv)
        out[self.paper_index] = np.asarray(paper_vector, dtype=float)
        return out

    def from_mapping(self, values: Mapping[str, float]) -> np.ndarray:
        """Return the tree-ordered vector of a {joint name: value} mapping of all 12 DOF."""
        missing = [n for n in DOF_NAMES if n not in values]
        if missing:
            raise KeyError(f'missing quiet-standing DOF {missing}')
        out = np.empty(self.nv)
        for name in DOF_NAMES:
            out[self.index(name)] = float(values[name])
        return out

    def segment_masses(self) -> np.ndarray:
        """Return the masses of the bodies of the tree (for checks)."""
        return np.array([inertia.mass for inertia in self.model.inertias])
