"""Pure update equations: Broyden, RLS, Kalman (shared and full covariance)."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st

from uvservo.estimation import (
    broyden_update,
    kalman_jacobian_update,
    kalman_measurement_matrix,
    rls_update,
)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), M=st.integers(1, 27), n=st.integers(1, 6))
def test_broyden_satisfies_secant_and_keeps_orthogonal_directions(seed, M, n):
    rng = np.random.default_rng(seed)
    J, dq, ds = rng.normal(size=(M, n)), rng.normal(size=n), rng.normal(size=M)
    J1 = broyden_update(J, dq, ds)
    np.testing.assert_allclose(J1 @ dq, ds, atol=1e-9 * (1 + np.abs(ds).max()))
    v = rng.normal(size=n)
    v -= dq * (v @ dq) / (dq @ dq)
    np.testing.assert_allclose(J1 @ v, J @ v, atol=1e-9)


def test_broyden_recovers_linear_map_from_orthogonal_steps():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(27, 6))
    J = A + rng.normal(size=A.shape)
    for dq in np.linalg.qr(rng.normal(size=(6, 6)))[0].T * 0.01:
        J = broyden_update(J, dq, A @ dq)
    np.testing.assert_allclose(J, A, atol=1e-12)


def test_broyden_guards_tiny_steps_and_checks_shapes():
    J = np.ones((3, 2))
    np.testing.assert_array_equal(broyden_update(J, np.array([1e-14, 0.0]), np.ones(3)), J)
    with pytest.raises(ValueError, match=r"dq must have shape \(2,\), got \(3,\)"):
        broyden_update(J, np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match=r"ds must have shape \(3,\), got \(2,\)"):
        broyden_update(J, np.ones(2), np.ones(2))
    with pytest.raises(ValueError, match="alpha"):
        broyden_update(J, np.ones(2), np.ones(3), alpha=2.5)


def test_rls_without_forgetting_equals_batch_ridge():
    rng = np.random.default_rng(1)
    M, n, K, p0 = 12, 6, 40, 10.0
    A = rng.normal(size=(M, n))
    J0 = A + rng.normal(size=A.shape)
    DQ = rng.normal(size=(K, n)) * 0.1
    DS = DQ @ A.T + 0.01 * rng.normal(size=(K, M))
    J, P = J0, p0 * np.eye(n)
    for dq, ds in zip(DQ, DS):
        J, P = rls_update(J, P, dq, ds, 1.0)
    # batch: min sum ||ds - J dq||^2 + (1/p0) ||J - J0||^2
    G = DQ.T @ DQ + np.eye(n) / p0
    J_batch = (DS.T @ DQ + J0 / p0) @ np.linalg.inv(G)
    np.testing.assert_allclose(J, J_batch, atol=1e-9)
    np.testing.assert_allclose(P, np.linalg.inv(G), atol=1e-9)


def test_rls_forgetting_tracks_a_changed_map_and_bounds_windup():
    rng = np.random.default_rng(2)
    A, B = rng.normal(size=(2, 12, 6))
    J, P = A.copy(), 1e4 * np.eye(6)
    for _ in range(200):
        dq = 0.01 * rng.normal(size=6)
        J, P = rls_update(J, P, dq, B @ dq, 0.9)
    np.testing.assert_allclose(J, B, atol=1e-8)
    # no excitation of joint 5: its variance is clipped instead of growing as 0.9^-t
    for _ in range(400):
        dq = np.r_[0.01 * rng.normal(size=5), 0.0]
        J, P = rls_update(J, P, dq, B @ dq, 0.9, max_covariance=1e6)
    assert np.all(np.isfinite(P)) and np.linalg.eigvalsh(P).max() <= 1e6 * (1 + 1e-9)
    with pytest.raises(ValueError, match=r"forgetting must be in \(0, 1\]"):
        rls_update(J, P, dq, B @ dq, 1.5)
    with pytest.raises(ValueError, match=r"P must have shape \(6, 6\), got \(5, 5\)"):
        rls_update(J, np.eye(5), dq, B @ dq, 0.9)


def _full_filter(J, p0, q_var, r_var):
    M, n = J.shape
    kf = KalmanFilter(dim_x=M * n, dim_z=M)
    kf.x = J.reshape(-1, 1).copy()
    kf.P = p0 * np.eye(M * n)
    kf.Q = q_var * np.eye(M * n)
    kf.R = r_var * np.eye(M)
    return kf


def test_measurement_matrix_maps_row_major_vec_to_J_dq():
    rng = np.random.default_rng(3)
    J, dq = rng.normal(size=(5, 3)), rng.normal(size=3)
    H = kalman_measurement_matrix(dq, 5)
    assert H.shape == (5, 15)
    np.testing.assert_allclose(H @ J.reshape(-1), J @ dq)


def test_shared_covariance_kalman_equals_full_filterpy_filter():
    rng = np.random.default_rng(4)
    M, n, p0, q_var, r_var = 12, 6, 0.5, 1e-4, 1e-3
    A = rng.normal(size=(M, n))
    J0 = A + 0.3 * rng.normal(size=A.shape)
    kf = _full_filter(J0, p0, q_var, r_var)
    J, P = J0, p0 * np.eye(n)
    for _ in range(25):
        dq = 0.05 * rng.normal(size=n)
        ds = A @ dq + 0.03 * rng.normal(size=M)
        kf.predict()
        kf.update(ds[:, None], H=kalman_measurement_matrix(dq, M))
        J, P = kalman_jacobian_update(J, P, dq, ds, q_var, r_var)
    np.testing.assert_allclose(J, kf.x.reshape(M, n), atol=1e-10)
    np.testing.assert_allclose(np.kron(np.eye(M), P), kf.P, atol=1e-10)


def test_kalman_update_checks_variances():
    with pytest.raises(ValueError, match="measurement_variance must be > 0"):
        kalman_jacobian_update(np.ones((2, 2)), np.eye(2), np.ones(2), np.ones(2), 0.0, 0.0)
