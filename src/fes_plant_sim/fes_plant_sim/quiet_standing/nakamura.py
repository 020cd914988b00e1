"""
Nakamura's inverse dynamics of a closed chain with passive joints, as paper 003 uses it.

Equation (2): with ``q = [q_a; q_p]`` (active, passive) and the loop-closure velocity constraint
``J_a qdot_a + J_p qdot_p = 0`` (``J_a``, ``J_p`` the columns of the right foot's Jacobian for
the active and passive DOF), ``qdot = W qdot_a`` with ``W = [I; -J_p^-1 J_a]`` and the active
torques are ``tau_a = W^T (M_t qddot + C_t qdot + N_t)``; the constraint forces drop out because
``W^T Phi^T = 0``. Equation (3) is the same in the active coordinates: ``M_hat = W^T M_t W``,
``N_hat = W^T N_t``. ``tau_a`` is unique exactly when ``J_p`` is non-singular, hence the rank
analysis of Table I. Here ``W`` is returned in tree order (rows of the active DOF are the
identity, rows of the passive DOF ``-J_p^-1 J_a``), which is the paper's ``W`` with its rows
permuted.
"""

from dataclasses import dataclass
from typing import Sequence, Tuple

from fes_plant_sim.quiet_standing.closed_chain import ClosedChain
from fes_plant_sim.quiet_standing.model import DOF_NAMES
import numpy as np
import pinocchio as pin

# Relative singular-value threshold (sigma_min / sigma_max) below which J_p counts as
# rank-deficient. J_p's rows are made dimensionless (linear rows divided by the body height) so
# the ratio compares like with like. Below 1e-3, W = -J_p^-1 J_a amplifies active velocities
# into passive ones more than a thousandfold, and tau_a is no longer a usable unique solution;
# over paper 003's test postures the two groups lie far on either side of it (full-rank sets
# >= 3e-2, rank-deficient sets <= 1e-6, see ``table1``).
RANK_RTOL = 1e-3


class SingularPassiveJacobian(ValueError):
    """J_p is rank-deficient: the active DOF do not fix the passive ones (no unique tau_a)."""


@dataclass(frozen=True)
class ActiveSplit:
    """A choice of active DOF: tree indices of the active and passive DOF."""

    active_names: Tuple[str, ...]
    active: Tuple[int, ...]
    passive: Tuple[int, ...]


def split(chain: ClosedChain, active_names: Sequence[str]) -> ActiveSplit:
    """Return the active/passive split of ``active_names`` (six DOF of ``DOF_NAMES``)."""
    names = tuple(active_names)
    unknown = [n for n in names if n not in DOF_NAMES]
    if unknown:
        raise KeyError(f'unknown quiet-standing DOF {unknown}; known: {list(DOF_NAMES)}')
    if len(set(names)) != len(names):
        raise ValueError(f'active DOF repeated: {list(names)}')
    if len(names) != 6:
        raise ValueError(f'paper 003 needs exactly six active DOF (N_a = 6), got {len(names)}')
    active = tuple(chain.standing.indices(names))
    passive = tuple(i for i in range(chain.nv) if i not in active)
    return ActiveSplit(names, active, passive)


def passive_jacobian(chain: ClosedChain, q: np.ndarray, which: ActiveSplit) -> np.ndarray:
    """Return J_p(q) (6x6), the loop-closure Jacobian's columns of the passive DOF."""
    return chain.constraint_jacobian(q)[:, list(which.passive)]


def scaled_singular_values(chain: ClosedChain, jacobian: np.ndarray) -> np.ndarray:
    """Return the singular values of a 6xN loop Jacobian with its linear rows made unitless."""
    scaled = np.array(jacobian, dtype=float)
    scaled[:3, :] /= chain.standing.height_m
    return np.linalg.svd(scaled, compute_uv=False)


def numerical_rank(singular_values: np.ndarray, rtol: float = RANK_RTOL) -> int:
    """Return the number of singular values above ``rtol`` times the largest."""
    if singular_values.size == 0 or singular_values[0] <= 0.0:
        return 0
    return int(np.sum(singular_values > rtol * singular_values[0]))


def w_matrix(chain: ClosedChain, q: np.ndarray, which: ActiveSplit,
             rtol: float = RANK_RTOL) -> np.ndarray:
    """
    Return W(q) (12x6, tree order) with qdot = W qdot_a on the constraint manifold.

    Raises ``SingularPassiveJacobian`` when J_p is rank-deficient at ``q``.
    """
    phi = chain.constraint_jacobian(q)
    j_a = phi[:, list(which.active)]
    j_p = phi[:, list(which.passive)]
    sigma = scaled_singular_values(chain, j_p)
    if numerical_rank(sigma, rtol) < 6:
        raise SingularPassiveJacobian(
            f'J_p is singular for active DOF {list(which.active_names)} '
            f'(singular values {np.array2string(sigma, precision=3)})')
    w = np.zeros((chain.nv, len(which.active)))
    w[list(which.active), :] = np.eye(len(which.active))
    w[list(which.passive), :] = -np.linalg.solve(j_p, j_a)
    return w


def reduced_gravity(chain: ClosedChain, q: np.ndarray, which: ActiveSplit) -> np.ndarray:
    """Return N_hat(q) = W^T N_t (paper 003 equation (3)), the active torques holding q still."""
    gravity = pin.computeGeneralizedGravity(chain.model, chain.data, q)
    return w_matrix(chain, q, which).T @ gravity


def reduced_mass(chain: ClosedChain, q: np.ndarray, which: ActiveSplit) -> np.ndarray:
    """Return M_hat(q) = W^T M_t W (paper 003 equation (3)), symmetric 6x6."""
    mass = pin.crba(chain.model, chain.data, q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    w = w_matrix(chain, q, which)
    return w.T @ mass @ w


def inverse_dynamics(chain: ClosedChain, q: np.ndarray, v: np.ndarray, a: np.ndarray,
                     which: ActiveSplit) -> np.ndarray:
    """Return tau_a = W^T (M_t qddot + C_t qdot + N_t) (paper 003 equation (2))."""
    full = pin.rnea(chain.model, chain.data, q, v, a)
    return w_matrix(chain, q, which).T @ full
