"""The model against eq. (1), the Lagrangian, constraints, reset maps and energy."""

import numpy as np
import pytest

from hopper_description.model import GROUND, STOP, Domain, HopperModel
from hopper_description.parameters import default_params


@pytest.fixture
def model():
    return HopperModel(default_params("double"))


def test_mass_matrix_is_eq_1(model):
    p = model.params
    M0, Mm, Mf = p.m_total, p.m_mover, p.m_foot
    paper = np.array([[M0, -Mm, Mf], [-Mm, Mm, 0.0], [Mf, 0.0, Mf]])
    np.testing.assert_allclose(model.M, paper, rtol=1e-15)


def test_bias_vector_is_eq_1_and_gradient_of_potential(model):
    p = model.params
    rng = np.random.default_rng(1)
    q, qd = rng.normal(size=3) * 0.05, rng.normal(size=3)
    F_p = p.k_p * q[1] + p.c_p * qd[1]
    F_s = p.k_s * q[2] + p.c_s * qd[2]
    paper = [p.c_b * qd[0] + p.m_total * p.g, F_p - p.m_mover * p.g, F_s + p.m_foot * p.g]
    np.testing.assert_allclose(model.H(q, qd), paper, rtol=1e-12)
    # Conservative part of H is the gradient of gravity + spring energy (explicit positions).
    eps = 1e-6
    grad = []
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = eps
        e_plus = model.energy(q + dq, qd)
        e_minus = model.energy(q - dq, qd)
        grad.append(
            ((e_plus.gravity + e_plus.spring) - (e_minus.gravity + e_minus.spring)) / (2 * eps)
        )
    np.testing.assert_allclose(grad, model.H(q, np.zeros(3)), rtol=1e-7)


def test_input_map_is_virtual_work_of_motor(model):
    # u pushes the mover down (-u on the mover) and the body up (+u): work u * dy.
    T = np.array([[1.0, 0.0, 0.0], [1.0, -1.0, 0.0]])
    np.testing.assert_allclose(T.T @ np.array([1.0, -1.0]), model.B)


@pytest.mark.parametrize("domain", list(Domain))
def test_constrained_accelerations_keep_contacts(model, domain):
    rng = np.random.default_rng(2)
    q, qd = rng.normal(size=3) * 0.02, rng.normal(size=3)
    J = model.jacobian(domain)
    qd = qd - np.linalg.pinv(J) @ (J @ qd) if J.shape[0] else qd
    acc = model.acceleration(q, qd, 37.0, domain)
    if J.shape[0]:
        np.testing.assert_allclose(J @ acc, 0.0, atol=1e-10)
    # Power balance: dE/dt = u y' - q'^T C q' (constraint forces do no work).
    E = lambda q_, qd_: model.energy(q_, qd_).total  # noqa: E731
    dt = 1e-7
    dE = (E(q + qd * dt, qd + acc * dt) - E(q - qd * dt, qd - acc * dt)) / (2 * dt)
    p_in, p_loss = model.power_balance(q, qd, 37.0)
    assert dE == pytest.approx(p_in - p_loss, rel=1e-5, abs=1e-6)


def test_affine_flow_equals_acceleration(model):
    rng = np.random.default_rng(3)
    for domain in Domain:
        A, b_u, b_0, (L_x, L_u, L_0) = model.affine_flow(domain)
        q, qd = rng.normal(size=3) * 0.02, rng.normal(size=3)
        x = np.concatenate([q, qd])
        np.testing.assert_allclose(
            (A @ x + b_u * 5.0 + b_0)[3:], model.acceleration(q, qd, 5.0, domain), atol=1e-9
        )
        np.testing.assert_allclose(
            L_x @ x + L_u * 5.0 + L_0, model.constraint_forces(q, qd, 5.0, domain), atol=1e-9
        )


def test_reset_maps(model):
    qd = np.array([-2.0, -0.3, 0.1])
    for domain in (Domain.STANCE_FREE, Domain.FLIGHT_LOCKED, Domain.STANCE_LOCKED):
        J = model.jacobian(domain)
        qd_plus = model.reset_map(qd, domain)
        np.testing.assert_allclose(J @ qd_plus, 0.0, atol=1e-14)
        loss = 0.5 * qd @ model.M @ qd - 0.5 * qd_plus @ model.M @ qd_plus
        assert loss == pytest.approx(model.impact_energy_loss(qd, domain), rel=1e-12)
        assert loss >= 0
    # Touchdown stops the foot only: body and mover keep their velocities.
    qd_plus = model.reset_map(qd, Domain.STANCE_FREE)
    assert qd_plus[0] == pytest.approx(qd[0]) and qd_plus[1] == pytest.approx(qd[1])
    # Lock: mover and body share one velocity; their momentum is conserved.
    p = model.params
    qd_plus = model.reset_map(qd, Domain.FLIGHT_LOCKED)

    def p_bm(v):
        return p.m_body * v[0] + p.m_mover * (v[0] - v[1])

    assert p_bm(qd_plus) == pytest.approx(p_bm(qd), rel=1e-13)


def test_zero_force_touchdown_from_locked_flight_enters_d3(model):
    p = model.params
    q = np.array([p.l_leg, 0.0, 0.0])
    qd = np.array([-2.4, 0.0, 0.0])
    domain, qd_plus = model.impact_domain(q, qd, (STOP, GROUND), 0.0)
    assert domain == Domain.STANCE_FREE
    assert model.foot_velocity(qd_plus) == pytest.approx(0.0, abs=1e-14)
    forces = model.contact_forces(q, qd_plus, 0.0, Domain.STANCE_LOCKED)
    assert forces[STOP] < 0  # holding the mover would need a pull: it leaves the stop


def test_augmented_flow_with_pd_matches_the_model(model):
    """The PD loop folded into the flow gives the accelerations and contact forces of the
    model driven by the total motor force u - kp y - kd y'."""
    rng = np.random.default_rng(4)
    kp, kd = 1000.0, 60.0
    for domain in Domain:
        Ab, Lb = model.augmented_flow(domain, kp, kd)
        q, qd = rng.normal(size=3) * 0.02, rng.normal(size=3)
        u_ff = 40.0
        X = np.concatenate([q, qd, [u_ff, 0.0, 1.0]])
        u_tot = u_ff - kp * q[1] - kd * qd[1]
        np.testing.assert_allclose(
            (Ab @ X)[3:6], model.acceleration(q, qd, u_tot, domain), atol=1e-8
        )
        np.testing.assert_allclose(Lb @ X, model.constraint_forces(q, qd, u_tot, domain), atol=1e-8)
