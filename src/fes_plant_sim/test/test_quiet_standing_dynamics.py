"""Tests of the closed-chain dynamics and of Nakamura's method (paper 003 eq. (1)-(3))."""

from fes_plant_sim.quiet_standing import nakamura
from fes_plant_sim.quiet_standing.closed_chain import (ChainParameters, ClosedChain,
                                                       gravity_torque, pulse)
from fes_plant_sim.quiet_standing.model import QuietStandingModel
from fes_plant_sim.quiet_standing.table1 import PAPER_TABLE_I
import numpy as np
import pytest

CASE_VI = PAPER_TABLE_I['VI']


@pytest.fixture(scope='module')
def chain() -> ClosedChain:
    return ClosedChain(QuietStandingModel())


@pytest.fixture(scope='module')
def swayed(chain):
    """Return a posture on the constraint manifold, with velocity, from a short pushed run."""
    trace = chain.simulate(lambda t, q, v: gravity_torque(chain, q) - 50.0 * v, 0.4, 1e-3,
                           wrench=pulse([-40.0, 30.0, 0.0, 0.0, 0.0, 5.0], 0.0, 0.4),
                           record_every=400)
    return trace.q[-1], trace.v[-1]


def test_loop_jacobian_matches_finite_differences(chain, swayed):
    q, _ = swayed
    phi = chain.constraint_jacobian(q)
    step = 1e-6
    for i in range(chain.nv):
        dq = np.zeros(chain.nv)
        dq[i] = step
        numeric = (chain.constraint_error(q + dq) - chain.constraint_error(q - dq)) / (2 * step)
        # log6 of a displacement differs from the local twist at second order only.
        assert numeric == pytest.approx(phi[:, i], abs=1e-4)


def test_swayed_posture_keeps_the_right_foot_on_the_ground(chain, swayed):
    q, v = swayed
    assert np.degrees(np.abs(q)).max() > 1.0  # the push did move the body
    error = chain.constraint_error(q)
    assert np.linalg.norm(error[:3]) < 1e-6
    assert np.linalg.norm(chain.constraint_jacobian(q) @ v) < 1e-6


def test_joint_gravity_compensation_holds_a_swayed_posture(chain, swayed):
    q, _ = swayed
    still = np.zeros(chain.nv)
    assert np.abs(chain.accelerations(q, still, gravity_torque(chain, q))).max() < 1e-6
    # ... and without it the posture does not hold.
    assert np.abs(chain.accelerations(q, still, np.zeros(chain.nv))).max() > 0.1


def test_nakamura_inverse_dynamics_recovers_the_forward_torques(chain, swayed):
    # Forward dynamics (KKT, constraint forces explicit) under six active torques and zero
    # passive ones; equation (2) must give back the six torques without the constraint forces.
    q, v = swayed
    which = nakamura.split(chain, CASE_VI)
    rng = np.random.default_rng(7)
    tau = np.zeros(chain.nv)
    tau[list(which.active)] = rng.uniform(-40.0, 40.0, 6)
    assert np.abs(chain.limit_torque(q, v)).max() == 0.0  # inside every range of motion
    a = chain.accelerations(q, v, tau)
    assert nakamura.inverse_dynamics(chain, q, v, a, which) == \
        pytest.approx(tau[list(which.active)], abs=1e-6)


def test_w_spans_the_constraint_null_space(chain, swayed):
    q, _ = swayed
    which = nakamura.split(chain, CASE_VI)
    w = nakamura.w_matrix(chain, q, which)
    assert np.abs(chain.constraint_jacobian(q) @ w).max() < 1e-10
    assert w[list(which.active), :] == pytest.approx(np.eye(6))
    m_hat = nakamura.reduced_mass(chain, q, which)
    assert m_hat == pytest.approx(m_hat.T)
    assert np.linalg.eigvalsh(m_hat).min() > 0.0


def test_reduced_gravity_is_the_static_torque_of_the_active_dof(chain, swayed):
    # N_hat = W^T N_t on the active DOF, zero on the passive, holds the closed chain still.
    q, _ = swayed
    which = nakamura.split(chain, CASE_VI)
    tau = np.zeros(chain.nv)
    tau[list(which.active)] = nakamura.reduced_gravity(chain, q, which)
    assert np.abs(chain.accelerations(q, np.zeros(chain.nv), tau)).max() < 1e-6


def test_baumgarte_pulls_a_violated_constraint_back(chain):
    standing = chain.standing
    q0 = standing.q_upright.copy()
    q0[standing.index('knee_right')] = 2e-3  # the right foot starts ~1 mm off its place
    hold = lambda t, q, v: gravity_torque(chain, q) - 50.0 * v  # noqa: E731
    start = np.linalg.norm(chain.constraint_error(q0)[:3])
    assert start > 5e-4
    stabilised = chain.simulate(hold, 0.3, 1e-3, q0=q0, record_every=300)
    assert stabilised.foot_position_error_m[-1] < 1e-3 * start
    free = ClosedChain(standing, ChainParameters(baumgarte_rate_1_s=0.0))
    unstabilised = free.simulate(hold, 0.3, 1e-3, q0=q0, record_every=300)
    assert unstabilised.foot_position_error_m[-1] > 0.5 * start


def test_joint_limits_are_one_sided_stops(chain):
    standing = chain.standing
    knee = standing.index('knee_left')
    k = chain.parameters.limit_stiffness_nm_rad
    q = standing.q_upright.copy()
    v = np.zeros(chain.nv)
    assert not chain.limit_torque(q, v).any()  # at the stop, no torque
    q[knee] = -0.01  # 0.01 rad of hyperextension: pushed back towards flexion
    assert chain.limit_torque(q, v)[knee] == pytest.approx(0.01 * k)
    v[knee] = 10.0  # leaving the stop fast: the damper may not pull it back in
    assert chain.limit_torque(q, v)[knee] == 0.0
    q[knee] = 0.5
    assert not chain.limit_torque(q, np.zeros(chain.nv)).any()  # inside the range


@pytest.mark.parametrize('field', ['baumgarte_rate_1_s', 'limit_stiffness_nm_rad',
                                   'limit_damping_nm_s_rad'])
def test_bad_chain_parameter_names_itself(field):
    with pytest.raises(ValueError, match=field):
        ChainParameters(**{field: float('nan')})


def test_diverging_law_is_reported_not_returned(chain):
    with pytest.raises(FloatingPointError, match='diverged'):
        chain.simulate(lambda t, q, v: 1e6 * q + 1e-3, 1.0, 1e-2, record_every=1)
