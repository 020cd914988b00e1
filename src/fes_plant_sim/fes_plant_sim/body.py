"""
The sagittal body of a patient: link lengths, masses, centres of mass and inertias, and its URDF.

One sagittal chain, rooted at the feet fixed to the ground: ankle -> shank -> knee -> thigh ->
hip -> trunk (with the arms) -> neck -> head-neck, as in paper 000's branch 1. The two legs are
lumped: each leg link carries the mass and inertia of both legs (Winter Table 4.1 doubled), and
the per-side muscle torques are summed on the one knee and hip. Masses and inertias come from
fes_plant_sim.anthropometry:

* shank, thigh, foot: Winter Table 4.1 (fraction, COM from the proximal end, radius about COM);
* trunk: Winter's trunk (greater trochanter to glenohumeral joint, COM at mid-length) with the
  sagittal radius of de Leva (1996) Table 4 (Winter gives none), plus both arms (Winter
  total arm) as a point mass at the shoulder: the hands hold the handles, so the arms move with
  the shoulder girdle to first order;
* head-neck: Winter (mass 8.1 %, COM at the ear canal, radius 0.495 of the C7 to ear-canal
  length); the ear canal at the eye height of Drillis and Contini (0.936 H) puts the COM at
  (0.936 - 0.818) / 0.182 = 0.648 of the shoulder-to-vertex length.

Joint coordinates follow docs/contracts.md: ankle + = dorsiflexion (the shank tilts forward),
knee + = flexion, hip + = flexion, neck + = flexion. World frame: x forward, z up, y to the
left; the ankle axis is at (0, 0, ankle_height).
"""

from dataclasses import dataclass
import sys
from typing import List, Optional, Tuple

from fes_plant_sim import anthropometry as an
from fes_plant_sim.patient import Profile

JOINTS = ('ankle', 'knee', 'hip', 'neck')
LINKS = ('shank', 'thigh', 'trunk', 'head')
# Sign of each joint's axis about the world +y axis (knee flexion rotates the thigh backwards).
AXIS_SIGN = (1.0, -1.0, 1.0, 1.0)
# Ear canal height over the shoulder as a share of the head-neck length (Drillis and Contini).
HEAD_COM_FRACTION = (0.936 - 0.818) / 0.182
# Heel behind the ankle axis as a share of the foot length (Winter Fig. 4.1 proportions: the
# lateral malleolus lies about a fifth of the foot length in front of the heel).
HEEL_BEHIND_ANKLE_FRACTION = 0.2


@dataclass(frozen=True)
class Link:
    """One moving link: length, mass, COM along it from its proximal joint, inertia about COM."""

    name: str
    length_m: float
    mass_kg: float
    com_m: float
    inertia_kg_m2: float


@dataclass(frozen=True)
class Body:
    """The lumped sagittal body of one profile."""

    links: Tuple[Link, ...]
    ankle_height_m: float
    foot_mass_kg: float
    foot_length_m: float
    total_mass_kg: float

    def link(self, name: str) -> Link:
        """Return the link called ``name``."""
        return self.links[LINKS.index(name)]


def _distal_com(segment: str, mass_kg: float, length_m: float) -> Link:
    # Winter measures shank and thigh COM from the proximal (upper) end; our links start at
    # the lower joint, so the COM is at (1 - fraction) of the length.
    row = an.WINTER[segment]
    return Link(segment, length_m, 2.0 * row.mass_fraction * mass_kg,
                (1.0 - row.com_from_proximal) * length_m,
                2.0 * an.segment_inertia(segment, mass_kg, length_m))


def build_body(profile: Profile) -> Body:
    """Return the lumped sagittal body of ``profile``."""
    m = profile.mass_kg
    seg = profile.segments
    shank = _distal_com('shank', m, seg.shank_m)
    thigh = _distal_com('thigh', m, seg.thigh_m)
    trunk_mass = an.segment_mass('trunk', m)
    trunk_radius = an.DE_LEVA[profile.sex]['trunk'].sagittal * seg.trunk_m
    arms_mass = 2.0 * an.segment_mass('total_arm', m)
    trunk = an.combine(((trunk_mass, an.segment_com('trunk', seg.trunk_m),
                         trunk_mass * trunk_radius ** 2),
                        (arms_mass, seg.trunk_m, 0.0)))
    head_mass = an.segment_mass('head_neck', m)
    head_com = HEAD_COM_FRACTION * seg.head_neck_m
    head_inertia = head_mass * (an.WINTER['head_neck'].gyration_com * head_com) ** 2
    links = (shank, thigh,
             Link('trunk', seg.trunk_m, trunk.mass_kg, trunk.com_from_proximal_m,
                  trunk.inertia_com_kg_m2),
             Link('head', seg.head_neck_m, head_mass, head_com, head_inertia))
    foot_mass = 2.0 * an.segment_mass('foot', m)
    total = foot_mass + sum(link.mass_kg for link in links)
    return Body(links, seg.ankle_height_m, foot_mass, seg.foot_length_m, total)


def _inertial(link: Link) -> str:
    # Planar motion uses only iyy; ixx equals it, izz (long axis) is a tenth (placeholder that
    # keeps the tensor physical for other tools).
    i = link.inertia_kg_m2
    return (f'    <inertial>\n      <origin xyz="0 0 {link.com_m:.10g}" rpy="0 0 0"/>\n'
            f'      <mass value="{link.mass_kg:.10g}"/>\n'
            f'      <inertia ixx="{i:.10g}" ixy="0" ixz="0" iyy="{i:.10g}" iyz="0" '
            f'izz="{0.1 * i:.10g}"/>\n    </inertial>\n')


def to_urdf(body: Body, name: str = 'patient') -> str:
    """Return the URDF of ``body``: a fixed foot and four revolute joints about y."""
    parts: List[str] = [f'<?xml version="1.0"?>\n<robot name="{name}">\n',
                        '  <link name="foot">\n',
                        _inertial(Link('foot', body.foot_length_m, body.foot_mass_kg,
                                       body.ankle_height_m / 2.0, 1e-3)),
                        '  </link>\n']
    parent, offset = 'foot', body.ankle_height_m
    for joint, link, sign in zip(JOINTS, body.links, AXIS_SIGN):
        parts.append(f'  <link name="{link.name}">\n{_inertial(link)}  </link>\n')
        parts.append(
            f'  <joint name="{joint}" type="revolute">\n'
            f'    <parent link="{parent}"/>\n    <child link="{link.name}"/>\n'
            f'    <origin xyz="0 0 {offset:.10g}" rpy="0 0 0"/>\n'
            f'    <axis xyz="0 {sign:.0f} 0"/>\n'
            f'    <limit lower="-3.14" upper="3.14" effort="1000" velocity="50"/>\n'
            f'  </joint>\n')
        parent, offset = link.name, link.length_m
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
