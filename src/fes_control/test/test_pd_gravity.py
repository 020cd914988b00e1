"""Tests of PD plus gravity compensation (paper 003 eq. (4)-(8)) and of section V's run."""

import math

from fes_common.contract import ANY_DEVICE_MAX_PULSE_WIDTH_US
from fes_control.controllers import pd_gravity
from fes_plant_sim import muscles, patient
from fes_plant_sim.quiet_standing import ClosedChain, DOF_NAMES, nakamura
from fes_plant_sim.quiet_standing import QuietStandingModel, section_v
import numpy as np
import pytest


@pytest.fixture(scope='module')
def chain() -> ClosedChain:
    return ClosedChain(QuietStandingModel())


@pytest.fixture(scope='module')
def law(chain) -> pd_gravity.PdGravityLaw:
    return pd_gravity.PdGravityLaw(chain)


@pytest.fixture(scope='module')
def run(law) -> section_v.SectionVRun:
    """Paper 003 section V: case VI, the 0.5 s push at the HAT COM, 5 s (sampled every 2 ms)."""
    return section_v.simulate(law, record_every=4)


@pytest.fixture(scope='module')
def lyapunov(law, run) -> np.ndarray:
    return np.array([law.lyapunov(q, v) for q, v in zip(run.trace.q, run.trace.v)])


def test_paper_gains_and_case(law):
    assert law.kp == 1000.0 and law.kv == 300.0
    assert set(law.split.active_names) == {'ankle_left', 'ankle_right', 'knee_left',
                                           'knee_right', 'hip_abduction_right', 'hip_left'}


def test_feet_drift_less_than_a_millimetre_over_the_5_s(run):
    assert run.trace.t[-1] == pytest.approx(5.0)
    assert run.trace.foot_position_error_m.max() < 1e-3
    assert run.trace.foot_rotation_error_rad.max() < math.radians(0.1)


def test_lyapunov_function_never_increases_after_the_push(run, lyapunov):
    after = run.trace.t >= section_v.PUSH_S
    v_after = lyapunov[after]
    assert v_after[0] > 1.0  # the push put energy in (J): the test is not vacuous
    increase = np.diff(v_after).max()
    # Within integration error: RK4 at 0.5 ms, a billionth of the energy at the push's end.
    assert increase <= 1e-9 * v_after[0]
    assert v_after[-1] < 1e-6 * v_after[0]


def test_lyapunov_derivative_is_the_damping_power(law, run, lyapunov):
    # Equation (8): dV/dt = -qdot_a^T Kv qdot_a, plus the power of what eq. (4) does not see:
    # the anatomical stops (the knees are held at full extension) and the push.
    trace = run.trace
    active = law.active
    power = []
    for t, q, v, limit in zip(trace.t, trace.q, trace.v, trace.limit_torque):
        wrench = run.wrench if t < section_v.PUSH_S else np.zeros(6)
        external = (law.chain.hat_jacobian(q) @ v) @ wrench
        power.append(-law.kv * v[active] @ v[active] + v @ limit + external)
    power = np.array(power)
    after = trace.t >= section_v.PUSH_S
    predicted = np.trapezoid(power[after], trace.t[after])
    measured = lyapunov[after][-1] - lyapunov[after][0]
    assert measured == pytest.approx(predicted, rel=0.01)
    assert np.abs(trace.limit_torque[after]).max() > 0.0  # the knee stop did act


def test_section_v_converges_within_2_s_as_in_the_paper(run):
    assert section_v.convergence_time_s(run.trace) < 2.0
    assert np.degrees(np.abs(run.trace.q[-1])).max() < 0.01


def test_largest_torque_is_at_the_hip_abductor_as_in_the_paper(run):
    figures = {f.name: f for f in section_v.dof_figures(run)}
    largest = max(figures.values(), key=lambda f: f.max_torque_nm)
    assert largest.name == 'hip_abduction_right'  # p4


def test_passive_dof_get_no_torque(law, run):
    passive = list(law.split.passive)
    assert not run.trace.control_torque[:, passive].any()
    assert np.abs(run.trace.control_torque[:, law.active]).max() > 10.0


def _on_the_manifold(chain: ClosedChain, q: np.ndarray) -> np.ndarray:
    """Return q moved (Gauss-Newton on the loop error) until the right foot is back in place."""
    q = q.copy()
    for _ in range(20):
        q -= np.linalg.pinv(chain.constraint_jacobian(q)) @ chain.constraint_error(q)
    assert np.linalg.norm(chain.constraint_error(q)) < 1e-12
    return q


def test_gravity_compensation_holds_any_equilibrium(chain):
    # A crouched, leaning posture as the equilibrium: with zero error and velocity, u = N_hat
    # must hold it still in the closed chain (forward dynamics, constraint forces explicit).
    standing = chain.standing
    values = dict.fromkeys(DOF_NAMES, 0.0)
    values.update(knee_left=0.15, knee_right=0.1, ankle_left=0.08, ankle_right=0.05,
                  hip_left=0.05, hip_abduction_left=0.03, hip_rotation_right=0.04)
    q_star = _on_the_manifold(chain, standing.from_mapping(values))
    assert np.abs(chain.limit_torque(q_star, np.zeros(chain.nv))).max() == 0.0
    held = pd_gravity.PdGravityLaw(chain, q_desired=q_star)
    still = np.zeros(chain.nv)
    assert np.abs(chain.accelerations(q_star, still, held(0.0, q_star, still))).max() < 1e-6
    # Without the gravity term the same posture sinks.
    assert np.abs(chain.accelerations(q_star, still, np.zeros(chain.nv))).max() > 0.1


def test_non_full_rank_active_set_is_rejected_as_singular(chain):
    no_abductor = ('ankle_left', 'ankle_right', 'knee_left', 'knee_right', 'hip_left',
                   'hip_right')
    with pytest.raises(nakamura.SingularPassiveJacobian):
        pd_gravity.PdGravityLaw(chain, no_abductor)
    config = pd_gravity.load_config()
    config['active_dof'] = list(no_abductor)
    with pytest.raises(pd_gravity.ControllerConfigError, match='active_dof'):
        pd_gravity.controller_from_config(config)


@pytest.mark.parametrize('key, value', [('kp_nm_rad', -1.0), ('kv_nm_s_rad', float('nan')),
                                        ('mass_kg', 0.0), ('channel_muscles', ['none'] * 7),
                                        ('current_ma', [200.0] * 8),
                                        ('patient_profile', 'nobody')])
def test_bad_config_fails_with_the_parameter_name(key, value):
    config = pd_gravity.load_config()
    config[key] = value
    with pytest.raises(pd_gravity.ControllerConfigError, match=key.split('_')[0]):
        pd_gravity.controller_from_config(config)


def _smoothstep_inverse(r: float) -> float:
    """Return x in [0, 1] with 3 x^2 - 2 x^3 = r (the plant's recruitment), from the roots."""
    roots = np.roots([-2.0, 3.0, 0.0, -r])
    real = [z.real for z in roots if abs(z.imag) < 1e-9 and -1e-9 <= z.real <= 1.0 + 1e-9]
    return min(real)


def test_recruitment_inverse_matches_the_muscle_model_by_hand():
    curve = pd_gravity.Recruitment(80.0, 300.0, 52.0, reference_current_ma=110.0,
                                   optimal_angle_rad=1.05, angle_width_rad=1.0)
    angle = 0.2
    factor = math.exp(-((angle - 1.05) / 1.0) ** 2)
    for torque in (0.5, 10.0, 20.0):
        width = curve.pulse_width_us(torque, 110.0, angle)
        x = _smoothstep_inverse(torque / (52.0 * factor))
        assert width == pytest.approx(80.0 + x * 220.0, abs=1e-6)
        assert curve.torque_nm(width, 110.0, angle) == pytest.approx(torque, rel=1e-9)
    # Twice the current, half the pulse width for the same charge (the plant's muscle model).
    assert curve.pulse_width_us(10.0, 55.0, angle) == \
        pytest.approx(2.0 * curve.pulse_width_us(10.0, 110.0, angle))
    # More than the muscle gives at this angle: saturation; nothing asked: off.
    assert curve.pulse_width_us(52.0 * factor * 1.01, 110.0, angle) == 300.0
    assert curve.pulse_width_us(500.0, 30.0, angle) == ANY_DEVICE_MAX_PULSE_WIDTH_US
    assert curve.pulse_width_us(0.0, 110.0) == 0.0 and curve.pulse_width_us(-5.0, 110.0) == 0.0
    assert curve.pulse_width_us(5.0, 0.0) == 0.0
    with pytest.raises(ValueError):
        pd_gravity.Recruitment(300.0, 80.0, 52.0)


@pytest.fixture()
def controller() -> pd_gravity.PdGravityController:
    return pd_gravity.controller_from_config(pd_gravity.load_config())


def _state(**angles: float):
    values = dict.fromkeys(DOF_NAMES, 0.0)
    values.update(angles)
    return values, dict.fromkeys(DOF_NAMES, 0.0)


def test_controller_routes_torques_to_channels(controller):
    angles, velocities = _state(knee_left=0.01, knee_right=-0.02)
    pulse_width, current = controller.step(0.0, angles, velocities)
    torques = dict(zip(controller.law.split.active_names, controller.torques_nm))
    profile = patient.load_named('subject_paper003')
    # Left knee flexed: an extension (negative) torque, to the left quadriceps on channel 1.
    assert torques['knee_left'] < 0.0
    quad = profile.muscles['quadriceps_left']
    factor = math.exp(-((0.01 - muscles.OPTIMAL_ANGLE_RAD['quadriceps'])
                        / quad.angle_width_rad) ** 2)
    share = -torques['knee_left'] / (quad.max_torque_nm * factor)
    assert 0.0 < share < 1.0
    x = _smoothstep_inverse(share)
    expected = quad.threshold_pw_us + x * (quad.saturation_pw_us - quad.threshold_pw_us)
    assert pulse_width[0] == pytest.approx(expected, abs=1e-6)
    assert controller.delivered_torque_nm['knee_left'] == pytest.approx(torques['knee_left'])
    assert current[0] == 110.0
    assert pulse_width[1] == 0.0 and current[1] == 0.0  # hamstrings off
    # The ankles have no channel in the contract's map: reported, not delivered.
    assert set(controller.unrealised_torque_nm) >= {'ankle_left', 'ankle_right'}
    assert controller.delivered_torque_nm['ankle_left'] == 0.0
    assert pulse_width[3] == 0.0 and pulse_width[7] == 0.0
    assert np.all(pulse_width <= ANY_DEVICE_MAX_PULSE_WIDTH_US)
    # Near full extension the quadriceps are weak (torque-angle factor): 3 deg of flexion asks
    # more than they give, and they saturate.
    pulse_width, _ = controller.step(0.01, *_state(knee_left=0.05))
    assert -controller.torques_nm[2] > quad.max_torque_nm * math.exp(-1.0)
    assert pulse_width[0] == quad.saturation_pw_us
    capacity = quad.max_torque_nm * math.exp(-((0.05 - muscles.OPTIMAL_ANGLE_RAD['quadriceps'])
                                               / quad.angle_width_rad) ** 2)
    assert controller.delivered_torque_nm['knee_left'] == pytest.approx(-capacity)


def test_controller_holds_its_output_on_bad_samples(controller):
    angles, velocities = _state(knee_left=0.05)
    good = controller.step(0.0, angles, velocities)
    angles['hip_left'] = float('nan')
    held = controller.step(0.01, angles, velocities)
    assert controller.rejected_samples == 1
    assert np.array_equal(held[0], good[0]) and np.array_equal(held[1], good[1])
    del angles['hip_left']
    with pytest.raises(KeyError, match='hip_left'):
        controller.step(0.02, angles, velocities)
    controller.reset()
    assert not controller.step(0.03, *_state())[0].any()  # upright, still: no torque
