"""The paper's RLS equations against batch (weighted) least squares."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from forkpilot.vision.rls import VergeRLS, coeffs_to_theta, regressor, theta_to_coeffs


def test_one_block_without_forgetting_is_least_squares(rng):
    y = np.linspace(120, 239, 12)
    x = 1e-3 * y**2 - 0.4 * y + 200 + rng.normal(0, 2, 12)
    rls = VergeRLS(1.0, (1e6, 1e6, 1e6))
    rls.update(y, x)
    a, b, c = rls.coeffs()
    ref = np.polyfit(y, x, 2)  # independent batch solution
    assert np.allclose([a, b, c], ref, rtol=1e-4, atol=1e-6)


def test_weighted_forgetting_matches_batch_solution(rng):
    lam, p0 = 0.7, np.array([50.0, 20.0, 5.0])
    theta0 = np.array([160.0, 10.0, -3.0])
    rls = VergeRLS(lam, tuple(p0))
    rls.reset(theta0)
    blocks = []
    for t in range(5):
        y = rng.uniform(120, 239, 9)
        x = 150 + 0.5 * (y - 180) + rng.normal(0, 3, 9)
        w = rng.uniform(0.1, 1.0, 9)
        rls.update(y, x, w)
        blocks.append((y, x, w))
    # batch: minimise sum_k lam^(T-k) sum w e^2 + lam^T (th - th0)' P0^-1 (th - th0)
    T = len(blocks)
    A = lam**T * np.diag(1 / p0)
    rhs = lam**T * np.diag(1 / p0) @ theta0
    for k, (y, x, w) in enumerate(blocks, start=1):
        phi = regressor(y)
        A += lam ** (T - k) * (phi * w) @ phi.T
        rhs += lam ** (T - k) * (phi * w) @ x
    ref = np.linalg.solve(A, rhs)
    assert np.allclose(rls.theta, ref, rtol=1e-9, atol=1e-7)
    assert np.allclose(np.linalg.inv(rls.P), A, rtol=1e-6)


def test_unit_weights_reduce_to_the_paper_equations(rng):
    """Equations (a)-(c) written literally with W = I."""
    lam = 0.8
    rls = VergeRLS(lam, (100.0, 100.0, 100.0))
    P, th = rls.P.copy(), rls.theta.copy()
    y = rng.uniform(120, 239, 7)
    x = rng.uniform(0, 319, 7)
    phi = regressor(y)
    y_hat = phi.T @ th
    P_new = (P - P @ phi @ np.linalg.inv(lam * np.eye(7) + phi.T @ P @ phi) @ phi.T @ P.T) / lam
    th_new = th + P_new @ phi @ (x - y_hat)
    rls.update(y, x)
    assert np.allclose(rls.P, P_new) and np.allclose(rls.theta, th_new)


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.05, 0.05), st.floats(-5, 5), st.floats(-500, 800))
def test_coefficient_conversion_round_trip(a, b, c):
    th = coeffs_to_theta(a, b, c)
    y = np.array([120.0, 180.0, 239.0])
    assert np.allclose(regressor(y).T @ th, a * y**2 + b * y + c, atol=1e-6)
    assert np.allclose(theta_to_coeffs(th), (a, b, c), rtol=1e-9, atol=1e-9)


def test_straightness_pseudo_measurement_matches_the_penalised_batch_solution(rng):
    """With straight_weight = ws every block adds ws·α² to its cost, so the batch reference is
    the weighted least squares of the forgetting test plus lam^(T-k)·ws on the α diagonal."""
    lam, p0, ws = 0.6, np.array([1e4, 1e4, 100.0]), 1.0
    rls = VergeRLS(lam, tuple(p0))
    T = 4
    A = lam**T * np.diag(1 / p0)
    rhs = np.zeros(3)
    for k in range(1, T + 1):
        y = rng.uniform(120, 239, 8)
        x = 100 + 0.3 * (y - 180) + 4e-3 * (y - 180) ** 2 + rng.normal(0, 2, 8)
        w = rng.uniform(0.1, 1.0, 8)
        rls.update(y, x, w, straight_weight=ws)
        phi = regressor(y)
        A += lam ** (T - k) * ((phi * w) @ phi.T + np.diag([0.0, 0.0, ws]))
        rhs += lam ** (T - k) * (phi * w) @ x
    ref = np.linalg.solve(A, rhs)
    assert np.allclose(rls.theta, ref, rtol=1e-9, atol=1e-7)
    # and the prior pulls the bend towards zero: |α| below the unpenalised fit's
    free = VergeRLS(lam, tuple(p0))
    rng2 = np.random.default_rng(0)
    stiff = VergeRLS(lam, tuple(p0))
    for _ in range(3):
        y = rng2.uniform(120, 239, 8)
        x = 100 + 5e-3 * (y - 180) ** 2
        free.update(y, x)
        stiff.update(y, x, straight_weight=ws)
    assert abs(stiff.theta[2]) < abs(free.theta[2])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-3.0, 0.5))
def test_inequality_constraint_is_the_constrained_least_squares_solution(seed, upper):
    """``constrain(g, upper)`` against the KKT system of the batch problem: minimise the RLS cost
    (Hessian P⁻¹ about the unconstrained estimate) subject to gᵀθ = upper when that is active,
    and leave θ alone when the estimate already satisfies gᵀθ ≤ upper."""
    rng = np.random.default_rng(seed)
    rls = VergeRLS(1.0, (1e4, 1e4, 100.0))
    y = rng.uniform(120, 239, 9)
    x = 200 + rng.uniform(-2, 1) * (y - 180) + rng.normal(0, 3, 9)
    w = rng.uniform(0.1, 1.0, 9)
    rls.update(y, x, w)
    theta_hat = rls.theta.copy()
    # batch normal equations of the same problem, built independently of P
    phi = regressor(y)
    H = np.diag(1 / np.array([1e4, 1e4, 100.0])) + (phi * w) @ phi.T
    g = np.array([0.0, 1.0, 2.0 * rng.uniform(-1, 1)]) / 60.0
    active = rls.constrain(g, upper)
    assert active == bool(g @ theta_hat > upper)
    if not active:
        assert np.array_equal(rls.theta, theta_hat)
        return
    kkt = np.block([[H, g[:, None]], [g[None, :], np.zeros((1, 1))]])
    ref = np.linalg.solve(kkt, np.concatenate([H @ theta_hat, [upper]]))[:3]
    assert np.allclose(rls.theta, ref, rtol=1e-7, atol=1e-6)
    assert abs(g @ rls.theta - upper) < 1e-9
