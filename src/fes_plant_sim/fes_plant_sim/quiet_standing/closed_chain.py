"""
Integrate the closed-chain forward dynamics of paper 003's equation (1) with both feet fixed.

The tree of ``model`` is rooted at the welded left foot; the right foot is held by a 6-D
loop-closure constraint ``Phi(q) v = 0`` (``Phi`` the right foot's Jacobian in its own frame).
The accelerations and the constraint wrench solve the KKT system

    [ M   Phi^T ] [  a     ]   [ tau + tau_limits + J_hat^T F_o - h(q, v) ]
    [ Phi   0   ] [ -lambda ] = [ -dPhi v - 2 w Phi v - w^2 e(q)          ]

with Baumgarte's stabilisation (paper 003 section V, [34]): the constraint error ``e`` (the
6-D log of the right foot's displacement from its upright placement) obeys
``e'' + 2 w e' + w^2 e = 0``, critically damped, so drift decays instead of accumulating.
Anatomical joint limits are one-sided spring-dampers that act only beyond the range of motion
(paper 003 section II, "passive joint torques [8]"); ``F_o`` is the external wrench at the HAT
COM in world axes, (force N, moment Nm) as in paper 003 section V.

Paper 003 integrates with a fixed-step Adams method (0.0002 s, RK4 start); here a fixed-step
classical Runge-Kutta (RK4) with the control law evaluated at every stage, which is
continuous-time control as in the paper.
"""

from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional

from fes_plant_sim.quiet_standing.model import QuietStandingModel
import numpy as np
import pinocchio as pin

# A torque law: (t_s, q, v) -> 12 joint torques (Nm, tree order).
TorqueLaw = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
# An external wrench at the HAT COM: t_s -> [fx, fy, fz, mx, my, mz] (N, Nm, world axes).
WrenchProfile = Callable[[float], np.ndarray]


@dataclass(frozen=True)
class ChainParameters:
    """
    Constraint stabilisation and joint-limit parameters (choices: paper 003 gives none).

    ``baumgarte_rate_1_s``: the natural rate w of the constraint error dynamics; fast
    against the body's sway (about 1 Hz), slow against the RK4 step (w dt << 1).
    ``limit_stiffness_nm_rad`` / ``limit_damping_nm_s_rad``: the anatomical stop beyond the
    range of motion; stiff enough that a 100 N push moves a joint a few degrees past it.
    """

    baumgarte_rate_1_s: float = 40.0
    limit_stiffness_nm_rad: float = 1000.0
    limit_damping_nm_s_rad: float = 30.0

    def __post_init__(self) -> None:
        for name in ('baumgarte_rate_1_s', 'limit_stiffness_nm_rad', 'limit_damping_nm_s_rad'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')


@dataclass
class Trace:
    """A simulated run: time (s), q and v (rad, rad/s, tree order), torques and drift."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    control_torque: np.ndarray
    limit_torque: np.ndarray
    foot_position_error_m: np.ndarray
    foot_rotation_error_rad: np.ndarray


class ClosedChain:
    """Constrained forward dynamics of the 12-DOF chain (one model, one data, not shared)."""

    def __init__(self, standing: QuietStandingModel,
                 parameters: ChainParameters = ChainParameters()):
        self.standing = standing
        self.parameters = parameters
        self.model = standing.model
        self.data = standing.model.createData()
        self.nv = standing.nv
        self._zero = np.zeros(self.nv)

    # --- kinematics of the loop closure -------------------------------------------------
    def constraint_error(self, q: np.ndarray) -> np.ndarray:
        """Return the right foot's 6-D displacement from upright, [linear m, angular rad]."""
        pin.framesForwardKinematics(self.model, self.data, q)
        placement = self.data.oMf[self.standing.foot_frame]
        return pin.log6(self.standing.foot_reference.actInv(placement)).vector.copy()

    def constraint_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Return Phi(q), the right foot's 6x12 Jacobian in its own frame [linear; angular]."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.standing.foot_frame,
                                    pin.ReferenceFrame.LOCAL).copy()

    def hat_jacobian(self, q: np.ndarray) -> np.ndarray:
        """Return the 6x12 Jacobian of the HAT COM in world axes [linear; angular]."""
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.standing.hat_com_frame,
                                    pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()

    # --- passive torques ----------------------------------------------------------------
    def limit_torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return the anatomical-stop torques: zero inside the range, restoring beyond it."""
        k = self.parameters.limit_stiffness_nm_rad
        d = self.parameters.limit_damping_nm_s_rad
        over = q - self.standing.upper
        under = q - self.standing.lower
        tau = np.zeros(self.nv)
        high = over > 0.0
        low = under < 0.0
        # One-sided: a stop pushes back but never pulls the joint into the stop.
        tau[high] = np.minimum(0.0, -k * over[high] - d * v[high])
        tau[low] = np.maximum(0.0, -k * under[low] - d * v[low])
        return tau

    # --- dynamics -----------------------------------------------------------------------
    def accelerations(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                      wrench_hat: Optional[np.ndarray] = None) -> np.ndarray:
        """Return the joint accelerations under ``tau`` (+ limits, + HAT wrench), feet fixed."""
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        mass = np.triu(data.M) + np.triu(data.M, 1).T
        rhs = np.asarray(tau, dtype=float) + self.limit_torque(q, v) - data.nle
        if wrench_hat is not None:
            jac_hat = pin.getFrameJacobian(model, data, self.standing.hat_com_frame,
                                           pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            rhs = rhs + jac_hat.T @ np.asarray(wrench_hat, dtype=float)
        phi = pin.getFrameJacobian(model, data, self.standing.foot_frame,
                                   pin.ReferenceFrame.LOCAL)
        placement = data.oMf[self.standing.foot_frame]
        error = pin.log6(self.standing.foot_reference.actInv(placement)).vector
        pin.forwardKinematics(model, data, q, v, self._zero)
        drift = pin.getFrameAcceleration(model, data, self.standing.foot_frame,
                                         pin.ReferenceFrame.LOCAL).vector
        w = self.parameters.baumgarte_rate_1_s
        gamma = -drift - 2.0 * w * (phi @ v) - w * w * error
        n = self.nv
        kkt = np.zeros((n + 6, n + 6))
        kkt[:n, :n] = mass
        kkt[:n, n:] = phi.T
        kkt[n:, :n] = phi
        solution = np.linalg.solve(kkt, np.concatenate([rhs, gamma]))
        return solution[:n]

    def simulate(self, torque_law: TorqueLaw, duration_s: float, dt_s: float = 5e-4,
                 q0: Optional[np.ndarray] = None, v0: Optional[np.ndarray] = None,
                 wrench: Optional[WrenchProfile] = None, record_every: int = 10) -> Trace:
        """
        Integrate from (q0, v0) (upright at rest by default) for ``duration_s``.

        RK4 with a fixed step; every ``record_every`` steps a sample goes into the trace.
        Raises ``FloatingPointError`` if the state stops being finite (a diverging law).
        """
        if not (duration_s > 0.0 and dt_s > 0.0 and record_every >= 1):
            raise ValueError('duration_s and dt_s must be > 0 and record_every >= 1')
        q = self.standing.q_upright.copy() if q0 is None else np.array(q0, dtype=float)
        v = np.zeros(self.nv) if v0 is None else np.array(v0, dtype=float)
        steps = int(round(duration_s / dt_s))

        def wrench_at(t: float) -> Optional[np.ndarray]:
            return None if wrench is None else wrench(t)

        def deriv(t: float, q_: np.ndarray, v_: np.ndarray):
            return v_, self.accelerations(q_, v_, torque_law(t, q_, v_), wrench_at(t))

        samples: Dict[str, List[Any]] = {'t': [], 'q': [], 'v': [], 'u': [], 'lim': [], 'ep': [],
                                         'er': []}

        def record(t: float) -> None:
            error = self.constraint_error(q)
            samples['t'].append(t)
            samples['q'].append(q.copy())
            samples['v'].append(v.copy())
            samples['u'].append(np.asarray(torque_law(t, q, v), dtype=float).copy())
            samples['lim'].append(self.limit_torque(q, v))
            samples['ep'].append(float(np.linalg.norm(error[:3])))
            samples['er'].append(float(np.linalg.norm(error[3:])))

        record(0.0)
        for step in range(steps):
            t = step * dt_s
            k1q, k1v = deriv(t, q, v)
            k2q, k2v = deriv(t + 0.5 * dt_s, q + 0.5 * dt_s * k1q, v + 0.5 * dt_s * k1v)
            k3q, k3v = deriv(t + 0.5 * dt_s, q + 0.5 * dt_s * k2q, v + 0.5 * dt_s * k2v)
            k4q, k4v = deriv(t + dt_s, q + dt_s * k3q, v + dt_s * k3v)
            q = q + dt_s / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            v = v + dt_s / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                raise FloatingPointError(f'state diverged at t = {t + dt_s:.4f} s')
            if (step + 1) % record_every == 0:
                record((step + 1) * dt_s)
        return Trace(np.array(samples['t']), np.array(samples['q']), np.array(samples['v']),
                     np.array(samples['u']), np.array(samples['lim']), np.array(samples['ep']),
                     np.array(samples['er']))


def gravity_torque(chain: ClosedChain, q: np.ndarray) -> np.ndarray:
    """Return the generalized gravity N_t(q) of the open tree (paper 003 equation (2))."""
    return pin.computeGeneralizedGravity(chain.model, chain.data, q).copy()


def pulse(wrench: np.ndarray, start_s: float, stop_s: float) -> WrenchProfile:
    """Return a wrench profile equal to ``wrench`` on [start_s, stop_s) and zero elsewhere."""
    value = np.asarray(wrench, dtype=float)
    if value.shape != (6,):
        raise ValueError(f'a HAT wrench has 6 components, got shape {value.shape}')
    zero = np.zeros(6)
    return lambda t: value if start_s <= t < stop_s else zero
