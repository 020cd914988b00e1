"""
Planar kinematics of the two-legged tree (fes_plant_sim.body) for points on its legs.

For a fixed set of points on the thighs and feet it gives, in a handful of numpy operations per
integration stage, the world positions (x, z), the Jacobian rows d(point)/dq, the velocities and
the acceleration at zero joint accelerations (a contact constraint's drift). Pinocchio is the
reference the tests hold it to.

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
            for link, joint in enumerate(JOINTS):
                row[index[f'{joint}_{side}']] = AXIS_SIGN[joint]
                self.angles[1 + len(LINKS) * leg + link] = row.copy()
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
        self._origin = np.zeros((m, nv))
        self._origin[:n, self.ix] = 1.0
        self._origin[n:2 * n, self.iz] = 1.0
        self._origin[2 * n:] = extra
        # The obliquity joint of each point's leg moves it along (sin psi_p, cos psi_p).
        self._carrier_x = np.zeros((m, nv))
        self._carrier_z = np.zeros((m, nv))
        self._carrier_x[np.arange(n), self.carriers[self.leg_of]] = 1.0
        self._carrier_z[n + np.arange(n), self.carriers[self.leg_of]] = 1.0

    def evaluate(self, q: np.ndarray, v: np.ndarray) -> Points:
        """Return the points' positions, Jacobian, velocities and drift at (q, v)."""
        n = self.count
        psi = self.angles @ q
        rate = self.angles @ v
        sin, cos = np.sin(psi), np.cos(psi)
        s = q[self.carriers][self.leg_of]
        s_rate = v[self.carriers][self.leg_of]
        sp, cp, wp = sin[0], cos[0], rate[0]
        position = self.a_sin @ sin + self.a_cos @ cos
        position[:n] += q[self.ix] + s * sp
        position[n:2 * n] += q[self.iz] + s * cp
        jacobian = (self.a_sin * cos - self.a_cos * sin) @ self.angles + self._origin + \
            self._carrier_x * sp + self._carrier_z * cp
        # The obliquity offset turns with the pelvis.
        jacobian[:n, self.ip] += s * cp
        jacobian[n:2 * n, self.ip] -= s * sp
        velocity = jacobian @ v
        squared = rate * rate
        drift = -(self.a_sin @ (sin * squared) + self.a_cos @ (cos * squared))
        drift[:n] += 2.0 * s_rate * wp * cp - s * wp * wp * sp
        drift[n:2 * n] += -2.0 * s_rate * wp * sp - s * wp * wp * cp
        return Points(position, jacobian, velocity, drift)

    def link_angles(self, q: np.ndarray) -> np.ndarray:
        """Return the absolute link angles: trunk, then thigh, shank, foot per leg (rad)."""
        return self.angles @ q

    def link_rates(self, v: np.ndarray) -> np.ndarray:
        """Return the absolute link angular velocities in the order of link_angles (rad/s)."""
        return self.angles @ v
