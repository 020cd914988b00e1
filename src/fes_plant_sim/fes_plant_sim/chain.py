"""
Planar kinematics of the two-legged tree (fes_plant_sim.body) for points on its legs.

For a fixed set of points on the thighs and feet it gives, in one compiled call
(fes_plant_sim.stage.chain_points), the world positions (x, z), the Jacobian rows d(point)/dq,
the velocities and the acceleration at zero joint accelerations (a contact constraint's drift).
Pinocchio is the reference the tests hold it to.

Every link angle is linear in q (psi = L q: trunk psi_p = pelvis_pitch, thigh psi_t = psi_p -
hip, shank psi_s = psi_t + knee, foot psi_f = psi_s - ankle, body.AXIS_SIGN), and a point is the
pelvis origin, plus its hip's obliquity offset s (along the pelvis axis (sin psi_p, cos psi_p)),
plus each link's vector rotated by that link's angle, R(psi) (x, z) = (x cos psi + z sin psi,
-x sin psi + z cos psi). So positions are constant matrices times sin(psi) and cos(psi), and the
Jacobian and drift follow by differentiating those.
"""

from dataclasses import dataclass
from typing import Mapping, Optional, Sequence, Tuple

from fes_common.contract import JOINTS, SIDES
from fes_plant_sim import stage
from fes_plant_sim.body import AXIS_SIGN, Body
import numpy as np

LINKS = ('thigh', 'shank', 'foot')   # the leg links below contract.JOINTS (hip, knee, ankle)


@dataclass
class Points:
    """The points at one state: rows are every point's x, then every point's z."""

    position: np.ndarray   # (2 n + extra rows,)
    jacobian: np.ndarray   # (2 n + extra rows, nv)
    velocity: np.ndarray   # (2 n + extra rows,)
    drift: np.ndarray      # (2 n + extra rows,): acceleration at zero q''


class Chain:
    """The kinematics of one body for points given on its leg links."""

    def __init__(self, body: Body, index: Mapping[str, int], nv: int,
                 points: Sequence[Tuple[str, int, float, float]],
                 extra_rows: Optional[np.ndarray] = None) -> None:
        """
        Prepare for ``points``: (link in LINKS, leg index in SIDES, x, z in the link's frame).

        ``index`` maps joint names (pelvis_x, pelvis_z, pelvis_pitch, neck, <joint>_<side>) to
        velocity indices. A link's frame is at its proximal joint: the thigh at the hip, the
        shank at the knee, the foot at the ankle. ``extra_rows``: constant Jacobian rows appended
        after the points' rows (their position, velocity and drift entries are left at zero for
        the caller).
        """
        self.nv = nv
        self.ix, self.iz, self.ip = index['pelvis_x'], index['pelvis_z'], index['pelvis_pitch']
        self.carriers = np.array([index[f'obliquity_{s}'] for s in SIDES])
        # Link angles: rows trunk, then (thigh, shank, foot) per leg.
        self.angles = np.zeros((1 + len(LINKS) * len(SIDES), nv))
        self.angles[0, self.ip] = 1.0
        for leg, side in enumerate(SIDES):
            row = self.angles[0].copy()
            for level, joint in enumerate(JOINTS):
                row[index[f'{joint}_{side}']] = AXIS_SIGN[joint]
                self.angles[1 + len(LINKS) * leg + level] = row.copy()
        n = len(points)
        self.count = n
        extra = np.zeros((0, nv)) if extra_rows is None else np.asarray(extra_rows, float)
        m = 2 * n + len(extra)
        # Position = origin + a_sin @ sin(psi) + a_cos @ cos(psi) + obliquity terms.
        self.a_sin = np.zeros((m, len(self.angles)))
        self.a_cos = np.zeros((m, len(self.angles)))
        self.leg_of = np.array([p[1] for p in points], int)
        down = {'thigh': body.thigh.length_m, 'shank': body.shank.length_m}
        for k, (link, leg, x, z) in enumerate(points):
            level = LINKS.index(link)
            vectors = [(0.0, -down[LINKS[i]]) for i in range(level)] + [(x, z)]
            for i, (lx, lz) in enumerate(vectors):
                column = 1 + len(LINKS) * leg + i
                self.a_cos[k, column] += lx
                self.a_sin[k, column] += lz
                self.a_sin[n + k, column] -= lx
                self.a_cos[n + k, column] += lz
        # The constant Jacobian part: origin rows, and the direction of each point's obliquity
        # offset (x rows times sin of the pitch, z rows times its cos).
        self.fixed = np.zeros((3, m, nv))
        self.fixed[0, :n, self.ix] = 1.0
        self.fixed[0, n:2 * n, self.iz] = 1.0
        self.fixed[0, 2 * n:] = extra
        self.carrier = self.carriers[self.leg_of].astype(np.int64)
        self.fixed[1, np.arange(n), self.carrier] = 1.0
        self.fixed[2, n + np.arange(n), self.carrier] = 1.0
        self.rows = m

    def evaluate(self, q: np.ndarray, v: np.ndarray) -> Points:
        """Return the points' positions, Jacobian, velocities and drift at (q, v)."""
        pvd = np.empty((3, self.rows))
        jacobian = np.empty((self.rows, self.nv))
        stage.chain_points(np.asarray(q, float), np.asarray(v, float), self.angles, self.a_sin,
                           self.a_cos, self.fixed, self.carrier, self.count, self.ix, self.iz,
                           self.ip, pvd, jacobian)
        return Points(pvd[0], jacobian, pvd[1], pvd[2])

    def link_angles(self, q: np.ndarray) -> np.ndarray:
        """Return the absolute link angles: trunk, then thigh, shank, foot per leg (rad)."""
        return self.angles @ q

    def link_rates(self, v: np.ndarray) -> np.ndarray:
        """Return the absolute link angular velocities in the order of link_angles (rad/s)."""
        return self.angles @ v
