"""
Contacts of the body with its surroundings: the soles on the floor and the thighs on the seat.

Soles (``Soles``): each foot stands on two points, the heel and the ball (body.sole_points).
A point on the floor is a rigid, unilateral contact: while it touches, the floor holds it
(Pinocchio's constrained dynamics, ``pinocchio.forwardDynamics`` with the contact rows and
Baumgarte stabilisation), and the contact force is part of the solution. The floor only pushes:
a point whose normal force would pull is released (it lifts off), and a free point that reaches
the floor lands with a plastic impact (``pinocchio.impulseDynamics``: its velocity into the
floor and along it become zero, and no other point is pulled). Friction is Coulomb's: a foot
sticks while its horizontal force stays within friction * its normal force, and otherwise
slides with the force at that bound against the slip until the slip stops. A foot with both
points down is held in x by its heel row only (the ball's x follows from the foot's pitch), so
the rows are never redundant. The decisions are taken at the start of each integration step
(the contact set is fixed within a step) and landings are found at its end.

Seat (``Cushion``): a compliant cushion (Hunt-Crossley spring-damper: the damping grows with the
depth, so a landing starts at zero force; it only pushes) under points of the thighs,
with elasto-plastic friction: each point is tied to an anchor on the cushion by a tangential
spring-damper whose force is bounded by friction * normal force; the anchor slides when the bound
is reached, so sticking and sliding follow without the stiff regularised friction law.
"""

from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple, Union

from fes_plant_sim import stage
import numpy as np

# Feet (chain foot points in this order): heel and ball of the left foot, then the right.
HEEL, BALL = 0, 1
POINTS_PER_FOOT = 2
FEET = 2
BAUMGARTE_RATE_1_S = 20.0     # chosen: constraint error decays in ~50 ms, rate * 10 ms << 1
RELEASE_TOLERANCE_N = 1e-6    # a normal force below -tolerance pulls: the point lifts off
STICK_SPEED_M_S = 1e-3        # a sliding foot sticks again below this slip speed
# Seat cushion friction: chosen (clothing on upholstery), and the tangential tie of a point.
SEAT_FRICTION = 1.0
SEAT_SHEAR_STIFFNESS_N_M = 20000.0   # chosen: 1-2 cm of shear under a seated body's load
SEAT_SHEAR_DAMPING_N_S_M = 500.0     # chosen


@dataclass
class SoleForces:
    """The floor's forces on the sole points (N): normal per point, horizontal per foot."""

    normal: np.ndarray = field(default_factory=lambda: np.zeros(FEET * POINTS_PER_FOOT))
    horizontal: np.ndarray = field(default_factory=lambda: np.zeros(FEET))


class Soles:
    """
    The four sole points' contact states (touching or free; a foot sticks or slides), anchors.

    Rows: the caller's stacked constraint rows; ``x_rows`` and ``z_rows`` are the rows of the
    sole points' x and z (points in the order heel left, ball left, heel right, ball right),
    ``extra_rows`` rows that are always active (the pelvic obliquity constraint).
    """

    def __init__(self, friction: float, x_rows: Union[Sequence[int], np.ndarray],
                 z_rows: Union[Sequence[int], np.ndarray], extra_rows: Sequence[int],
                 row_count: int) -> None:
        self.friction = friction
        self.x_rows = np.array(x_rows, int)
        self.z_rows = np.array(z_rows, int)
        self.extra_rows = list(extra_rows)
        self.row_count = row_count
        count = FEET * POINTS_PER_FOOT
        self.touching = np.zeros(count, bool)
        self.target = np.zeros(row_count)      # x anchors on the x rows, the floor (0) on z
        self.sliding = np.zeros(FEET)           # 0 sticks, +1/-1: slides forward/backward
        self.slide_force = np.zeros(count)      # held over a step (N, along x)
        self.lift_offs = self.landings = self.slips = 0
        self._rows: Optional[np.ndarray] = None

    def reset(self, x: np.ndarray) -> None:
        """Put every point down and stuck where it is (``x``: the sole points' x)."""
        self.touching[:] = True
        self.target[self.x_rows] = x
        self.sliding[:] = 0.0
        self.slide_force[:] = 0.0
        self.lift_offs = self.landings = self.slips = 0
        self._rows = None

    def disable(self) -> None:
        """Lift every point (a body in the air, for physics checks)."""
        self.touching[:] = False
        self.sliding[:] = 0.0
        self.slide_force[:] = 0.0
        self._rows = None

    def x_row_point(self, foot: int) -> int:
        """Return the point whose x row holds ``foot`` (heel first), or -1 (free or sliding)."""
        if self.sliding[foot] != 0.0:
            return -1
        for point in (foot * POINTS_PER_FOOT + HEEL, foot * POINTS_PER_FOOT + BALL):
            if self.touching[point]:
                return point
        return -1

    def rows(self) -> np.ndarray:
        """Return the active constraint rows: holding points' x, touching points' z, extras."""
        if self._rows is None:
            held = [p for p in (self.x_row_point(f) for f in range(FEET)) if p >= 0]
            down = [p for p in range(FEET * POINTS_PER_FOOT) if self.touching[p]]
            self._rows = np.array([self.x_rows[p] for p in held] +
                                  [self.z_rows[p] for p in down] + self.extra_rows, int)
            self._held, self._down = held, down
        return self._rows

    def _changed(self, x: np.ndarray) -> None:
        # A point that starts holding its foot in x is anchored where it is now.
        before = set(self._held) if self._rows is not None else set()
        self._rows = None
        self.rows()
        for point in self._held:
            if point not in before:
                self.target[self.x_rows[point]] = x[point]

    def forces(self, lam: np.ndarray) -> SoleForces:
        """Return the floor's forces from the constraint forces of the active rows."""
        self.rows()
        result = SoleForces(normal=np.zeros(FEET * POINTS_PER_FOOT), horizontal=np.zeros(FEET))
        held = len(self._held)
        for k, point in enumerate(self._held):
            result.horizontal[point // POINTS_PER_FOOT] = lam[k]
        for k, point in enumerate(self._down):
            result.normal[point] = lam[held + k]
        for foot in range(FEET):
            if self.sliding[foot] != 0.0:
                span = slice(foot * POINTS_PER_FOOT, (foot + 1) * POINTS_PER_FOOT)
                result.horizontal[foot] = float(np.sum(self.slide_force[span]))
        return result

    def release(self, lam: np.ndarray, x: np.ndarray) -> bool:
        """Lift the point that pulls most, or start a foot's slip; return whether rows changed."""
        forces = self.forces(lam)
        pulling = np.where(self.touching, forces.normal, np.inf)
        worst = int(np.argmin(pulling))
        if pulling[worst] < -RELEASE_TOLERANCE_N:
            self.touching[worst] = False
            self.lift_offs += 1
            self._changed(x)
            return True
        for foot in range(FEET):
            if self.sliding[foot] != 0.0 or self.x_row_point(foot) < 0:
                continue
            span = slice(foot * POINTS_PER_FOOT, (foot + 1) * POINTS_PER_FOOT)
            if abs(forces.horizontal[foot]) > self.friction * float(np.sum(forces.normal[span])):
                # It slides away from the force the floor would have needed to hold it.
                self.sliding[foot] = -np.sign(forces.horizontal[foot])
                self.slips += 1
                self._changed(x)
                return True
        return False

    def hold_slides(self, lam: np.ndarray, x: np.ndarray, vx: np.ndarray) -> bool:
        """Fix each sliding foot's friction force for the step, or let it stick again."""
        forces = self.forces(lam)
        changed = False
        for foot in range(FEET):
            if self.sliding[foot] == 0.0:
                continue
            span = slice(foot * POINTS_PER_FOOT, (foot + 1) * POINTS_PER_FOOT)
            down = self.touching[span]
            slip = float(np.mean(vx[span][down])) if down.any() else 0.0
            if not down.any() or slip * self.sliding[foot] < STICK_SPEED_M_S:
                self.sliding[foot] = 0.0
                self.slide_force[span] = 0.0
                changed = True
                continue
            self.slide_force[span] = -self.sliding[foot] * self.friction * np.maximum(
                forces.normal[span], 0.0) * down
        if changed:
            self._changed(x)
        return changed

    def land(self, x: np.ndarray, z: np.ndarray) -> bool:
        """Put down the free points that reached the floor; return whether any did."""
        new = (~self.touching) & (z <= 0.0)
        if not new.any():
            return False
        self.touching |= new
        self.landings += int(np.count_nonzero(new))
        self._changed(x)
        return True

    def lift_pulled(self, impulses: np.ndarray, x: np.ndarray) -> bool:
        """Lift the point whose landing impulse pulls most; return whether one did."""
        normal = self.forces(impulses).normal
        pulling = np.where(self.touching, normal, np.inf)
        worst = int(np.argmin(pulling))
        if pulling[worst] < 0.0:
            self.touching[worst] = False
            self._changed(x)
            return True
        return False


class Cushion:
    """The seat under the thigh points: normal spring-damper and elasto-plastic friction."""

    def __init__(self, height_m: float, front_m: float, stiffness_n_m: float,
                 damping_s_m: float, count: int) -> None:
        """``stiffness_n_m``: per contact point; ``damping_s_m``: the Hunt-Crossley factor."""
        self.height = height_m
        self.front = front_m
        self.stiffness = stiffness_n_m
        self.damping = damping_s_m
        self.anchor_x = np.zeros(count)

    def reset(self, x: np.ndarray) -> None:
        """Tie every point's anchor to where it is."""
        self.anchor_x = np.array(x, float)

    def parameters(self) -> Tuple[float, ...]:
        """Return height, front, stiffness, damping, friction, shear stiffness and damping."""
        return (self.height, self.front, self.stiffness, self.damping, SEAT_FRICTION,
                SEAT_SHEAR_STIFFNESS_N_M, SEAT_SHEAR_DAMPING_N_S_M)

    def forces(self, x: np.ndarray, z: np.ndarray, vx: np.ndarray,
               vz: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return the cushion's forces on the points (x, z; N); zero off the cushion."""
        fx, fz = np.zeros(len(self.anchor_x)), np.zeros(len(self.anchor_x))
        stage.cushion_forces(*(np.asarray(a, float) for a in (x, z, vx, vz)), self.anchor_x,
                             *self.parameters(), fx, fz)
        return fx, fz

    def slide_anchors(self, x: np.ndarray, z: np.ndarray, vx: np.ndarray,
                      vz: np.ndarray) -> None:
        """After a step: anchors follow free points and slide with points beyond the bound."""
        stage.cushion_slide(*(np.asarray(a, float) for a in (x, z, vx, vz)), self.anchor_x,
                            *self.parameters()[:-1])

    def engaged(self, x: np.ndarray, z: np.ndarray, margin_m: float) -> bool:
        """Return whether any point is within ``margin_m`` of the cushion."""
        return bool(np.any((z < self.height + margin_m) & (x < self.front + margin_m)))
