"""
The body of a patient in the sit-stand-sit task: link table, contact points and its URDF.

A sagittal tree rooted at the pelvis, which floats in the plane (x, z and pitch of the trunk):

    world -> pelvis_x -> pelvis_z -> pelvis_pitch: trunk (with the arms)
        trunk -> neck: head-neck
        trunk -> obliquity_<side> -> hip_<side>: thigh -> knee_<side>: shank
              -> ankle_<side>: foot                                  (<side> = left, right)

Each leg has its own thigh, shank and foot (Winter 2009 Table 4.1 per leg) in its own
parasagittal plane, half the hip joint width to either side. The feet are free bodies: the
ground holds them only through contact (fes_plant_sim.contact), so a foot can lift, rock on its
heel or its ball, and never pulls on the floor.

Pelvic obliquity: with both feet on the floor and one pelvis, two legs in one plane could only
bend alike. What lets one knee bend more than the other is the pelvis dropping on that side. The
model gives each hip a prismatic joint along the pelvis's vertical axis (``obliquity_<side>``),
held opposite to the other one by a constraint (obliquity_left + obliquity_right = 0), so one
hip drops by as much as the other rises: pelvic obliquity of angle 2 s / hip width for small
angles, with the legs staying in their parasagittal planes (hip ab/adduction takes the tilt).
The trunk does not roll with it: the patient holds it upright with the arms (paper 002 II.A:
"use their upper limbs to balance in the transverse plane"). Winter's pelvis mass (L4-L5 to the
greater trochanters) is carried as two point masses at the hip joint centres, on the obliquity
joints; the rest of the trunk keeps the trunk's COM and sagittal inertia unchanged, so for
motion without obliquity the upper body is exactly Winter's trunk.

Masses and inertias (fes_plant_sim.anthropometry):

* thigh, shank, foot: Winter Table 4.1 per leg (fraction, COM from the proximal end, radius of
  gyration about the COM); the foot's length for Winter's radius is malleolus to the metatarsal
  heads, its COM half-way (Winter) and half the ankle height above the sole (chosen);
* trunk: Winter's trunk (greater trochanter to glenohumeral joint, COM at mid-length) with the
  sagittal radius of de Leva (1996) Table 4 (Winter gives none), plus both arms (Winter total
  arm) as a point mass at the shoulder: the hands hold the handles, so the arms move with the
  shoulder girdle to first order;
* head-neck: Winter (mass 8.1 %, COM at the ear canal, radius 0.495 of the C7 to ear-canal
  length); the ear canal at the eye height of Drillis and Contini (0.936 H) puts the COM at
  (0.936 - 0.818) / 0.182 = 0.648 of the shoulder-to-vertex length.

Joint coordinates follow docs/contracts.md (each joint's axis sign makes q the contract angle):
ankle + = dorsiflexion, knee + = flexion, hip + = flexion, neck + = flexion, pelvis_pitch + =
the trunk leaning forward; obliquity_<side> + = that hip higher. World frame: x forward, z up,
y to the left; the ankles stand at x = 0, the sole on z = 0.
"""

from dataclasses import dataclass
import sys
from typing import List, Optional, Tuple

from fes_common.contract import SIDES
from fes_plant_sim import anthropometry as an
from fes_plant_sim.patient import Profile

ROOT_JOINTS = ('pelvis_x', 'pelvis_z', 'pelvis_pitch')
LEG_JOINTS = ('obliquity', 'hip', 'knee', 'ankle')   # per side, from the pelvis down
# Sign of each revolute joint's axis about the world +y axis (a flexing hip swings the thigh
# forward, which is a rotation about -y for a thigh hanging down).
AXIS_SIGN = {'pelvis_pitch': 1.0, 'neck': 1.0, 'hip': -1.0, 'knee': 1.0, 'ankle': -1.0}
# Ear canal height over the shoulder as a share of the head-neck length (Drillis and Contini).
HEAD_COM_FRACTION = (0.936 - 0.818) / 0.182
# Heel behind the ankle axis as a share of the foot length (Winter Fig. 4.1 proportions: the
# lateral malleolus lies about a fifth of the foot length in front of the heel).
HEEL_BEHIND_ANKLE_FRACTION = 0.2
# The two points a foot stands on, from the back of the heel along the sole: the heel pad (the
# insole's heel cell, docs/contracts.md) and the metatarsal heads (the ball of the foot; chosen:
# three quarters of the foot length, where the toes' flexion crease lies).
HEEL_CONTACT_M = 0.02
BALL_CONTACT_FRACTION = 0.75


@dataclass(frozen=True)
class Link:
    """One moving link: length, mass, COM (x forward, z along the link) and inertia about it."""

    name: str
    length_m: float
    mass_kg: float
    com_x_m: float
    com_z_m: float
    inertia_kg_m2: float


@dataclass(frozen=True)
class Body:
    """The two-legged sagittal body of one profile (one leg's links serve both legs)."""

    trunk: Link            # frame at the mid-hip point, z up the trunk; includes the arms
    head: Link             # frame at the shoulder (neck joint)
    thigh: Link            # frame at the hip, the link hangs along -z
    shank: Link            # frame at the knee
    foot: Link             # frame at the ankle; COM forward of it and below
    pelvis_mass_kg: float  # both hips' point masses together (on the obliquity joints)
    hip_width_m: float     # between the hip joint centres
    ankle_height_m: float
    foot_length_m: float
    heel_x_m: float        # heel contact point, forward of the ankle (negative: behind)
    ball_x_m: float        # ball (metatarsal heads) contact point, forward of the ankle
    total_mass_kg: float

    def sole_points(self) -> Tuple[Tuple[float, float], Tuple[float, float]]:
        """Return the heel and ball contact points (x, z) in the foot frame (at the ankle)."""
        return (self.heel_x_m, -self.ankle_height_m), (self.ball_x_m, -self.ankle_height_m)


def _leg_link(segment: str, mass_kg: float, length_m: float) -> Link:
    # Winter measures thigh and shank COMs from the proximal (upper) joint; the link hangs down.
    row = an.WINTER[segment]
    return Link(segment, length_m, row.mass_fraction * mass_kg, 0.0,
                -row.com_from_proximal * length_m, an.segment_inertia(segment, mass_kg, length_m))


def build_body(profile: Profile) -> Body:
    """Return the body of ``profile``."""
    m = profile.mass_kg
    seg = profile.segments
    # Upper body: Winter's trunk plus both arms at the shoulder, about the mid-hip point.
    trunk_mass = an.segment_mass('trunk', m)
    trunk_radius = an.DE_LEVA[profile.sex]['trunk'].sagittal * seg.trunk_m
    arms_mass = 2.0 * an.segment_mass('total_arm', m)
    upper = an.combine(((trunk_mass, an.segment_com('trunk', seg.trunk_m),
                         trunk_mass * trunk_radius ** 2),
                        (arms_mass, seg.trunk_m, 0.0)))
    about_hips = upper.inertia_com_kg_m2 + upper.mass_kg * upper.com_from_proximal_m ** 2
    # The pelvis share moves to the hip joint centres (on the axis: no sagittal inertia there).
    pelvis_mass = an.segment_mass('pelvis', m)
    rest_mass = upper.mass_kg - pelvis_mass
    rest_com = upper.mass_kg * upper.com_from_proximal_m / rest_mass
    trunk = Link('trunk', seg.trunk_m, rest_mass, 0.0, rest_com,
                 about_hips - rest_mass * rest_com ** 2)
    head_mass = an.segment_mass('head_neck', m)
    head_com = HEAD_COM_FRACTION * seg.head_neck_m
    head = Link('head', seg.head_neck_m, head_mass, 0.0, head_com,
                head_mass * (an.WINTER['head_neck'].gyration_com * head_com) ** 2)
    heel_x = HEEL_CONTACT_M - HEEL_BEHIND_ANKLE_FRACTION * seg.foot_length_m
    ball_x = (BALL_CONTACT_FRACTION - HEEL_BEHIND_ANKLE_FRACTION) * seg.foot_length_m
    # Winter's foot runs from the lateral malleolus to the metatarsal heads, COM half-way.
    foot_mass = an.segment_mass('foot', m)
    foot = Link('foot', ball_x, foot_mass, 0.5 * ball_x, -0.5 * seg.ankle_height_m,
                an.segment_inertia('foot', m, ball_x))
    thigh = _leg_link('thigh', m, seg.thigh_m)
    shank = _leg_link('shank', m, seg.shank_m)
    total = trunk.mass_kg + head.mass_kg + pelvis_mass + 2.0 * (
        thigh.mass_kg + shank.mass_kg + foot.mass_kg)
    return Body(trunk, head, thigh, shank, foot, pelvis_mass, seg.hip_joint_width_m,
                seg.ankle_height_m, seg.foot_length_m, heel_x, ball_x, total)


def _inertial(mass: float, x: float, z: float, inertia: float) -> str:
    # Planar motion uses only iyy; ixx equals it, izz (long axis) is a tenth (keeps the tensor
    # physical for other tools).
    return (f'    <inertial>\n      <origin xyz="{x:.10g} 0 {z:.10g}" rpy="0 0 0"/>\n'
            f'      <mass value="{mass:.10g}"/>\n'
            f'      <inertia ixx="{inertia:.10g}" ixy="0" ixz="0" iyy="{inertia:.10g}" iyz="0" '
            f'izz="{0.1 * inertia:.10g}"/>\n    </inertial>\n')


def _link(name: str, link: Optional[Link] = None, point_mass: float = 0.0) -> str:
    if link is not None:
        inertial = _inertial(link.mass_kg, link.com_x_m, link.com_z_m, link.inertia_kg_m2)
    elif point_mass > 0.0:
        inertial = _inertial(point_mass, 0.0, 0.0, 0.0)
    else:
        inertial = ''
    return f'  <link name="{name}">\n{inertial}  </link>\n'


def _joint(name: str, kind: str, parent: str, child: str, xyz: Tuple[float, float, float],
           axis: Tuple[float, float, float]) -> str:
    limit = '-3.14" upper="3.14' if kind == 'revolute' else '-10" upper="10'
    return (f'  <joint name="{name}" type="{kind}">\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="{xyz[0]:.10g} {xyz[1]:.10g} {xyz[2]:.10g}" rpy="0 0 0"/>\n'
            f'    <axis xyz="{axis[0]:.0f} {axis[1]:.0f} {axis[2]:.0f}"/>\n'
            f'    <limit lower="{limit}" effort="1000" velocity="50"/>\n'
            f'  </joint>\n')


def _y_axis(joint: str) -> Tuple[float, float, float]:
    return (0.0, AXIS_SIGN[joint], 0.0)


def to_urdf(body: Body, name: str = 'patient') -> str:
    """Return the URDF of ``body``: the pelvis floating in the plane, head and two legs."""
    parts: List[str] = [f'<?xml version="1.0"?>\n<robot name="{name}">\n',
                        _link('world'), _link('pelvis_x_link'), _link('pelvis_z_link'),
                        _link('trunk', body.trunk), _link('head', body.head),
                        _joint('pelvis_x', 'prismatic', 'world', 'pelvis_x_link', (0, 0, 0),
                               (1, 0, 0)),
                        _joint('pelvis_z', 'prismatic', 'pelvis_x_link', 'pelvis_z_link',
                               (0, 0, 0), (0, 0, 1)),
                        _joint('pelvis_pitch', 'revolute', 'pelvis_z_link', 'trunk', (0, 0, 0),
                               _y_axis('pelvis_pitch')),
                        _joint('neck', 'revolute', 'trunk', 'head', (0, 0, body.trunk.length_m),
                               _y_axis('neck'))]
    for side in SIDES:
        y = 0.5 * body.hip_width_m * (1.0 if side == 'left' else -1.0)
        parts += [_link(f'pelvis_{side}', point_mass=0.5 * body.pelvis_mass_kg),
                  _link(f'thigh_{side}', body.thigh), _link(f'shank_{side}', body.shank),
                  _link(f'foot_{side}', body.foot),
                  _joint(f'obliquity_{side}', 'prismatic', 'trunk', f'pelvis_{side}',
                         (0, y, 0), (0, 0, 1)),
                  _joint(f'hip_{side}', 'revolute', f'pelvis_{side}', f'thigh_{side}',
                         (0, 0, 0), _y_axis('hip')),
                  _joint(f'knee_{side}', 'revolute', f'thigh_{side}', f'shank_{side}',
                         (0, 0, -body.thigh.length_m), _y_axis('knee')),
                  _joint(f'ankle_{side}', 'revolute', f'shank_{side}', f'foot_{side}',
                         (0, 0, -body.shank.length_m), _y_axis('ankle'))]
    parts.append('</robot>\n')
    return ''.join(parts)


def main(argv: Optional[List[str]] = None) -> int:
    """Print the URDF of a profile: ``python -m fes_plant_sim.body [PROFILE]``."""
    from fes_plant_sim.patient import load_named
    args = sys.argv[1:] if argv is None else argv
    profile = load_named(args[0] if args else 'p3_paper000')
    sys.stdout.write(to_urdf(build_body(profile), profile.name))
    return 0


if __name__ == '__main__':
    sys.exit(main())
