"""Local L2 fit, eq. 6, with prior regularisation."""

import numpy as np
import pytest

from uvservo.estimation import neighbourhood_differences, solve_jacobian_lstsq


@pytest.mark.parametrize("M", [27, 12])
def test_lstsq_recovers_linear_map_from_spanning_samples(M):
    rng = np.random.default_rng(M)
    A, b = rng.normal(size=(M, 6)), rng.normal(size=M)
    Q = rng.normal(size=(40, 6)) * 0.05
    S = Q @ A.T + b
    dq, ds = neighbourhood_differences(Q[0], S[0], Q[1:], S[1:])
    J, diag = solve_jacobian_lstsq(dq, ds)
    np.testing.assert_allclose(J, A, atol=1e-10)
    assert diag.n_samples == 39 and diag.rank == 6 and np.isfinite(diag.condition)
    assert diag.singular_values.shape == (6,) and diag.residual_rms < 1e-12
    # the affine fit (intercept free) recovers the same map and the offset
    J2, diag2 = solve_jacobian_lstsq(Q, S, fit_offset=True)
    np.testing.assert_allclose(J2, A, atol=1e-10)
    np.testing.assert_allclose(diag2.offset, b, atol=1e-10)


def _line_samples(rng, A, direction, K=15):
    t = np.linspace(-0.05, 0.05, K)
    dq = t[:, None] * direction
    return dq, dq @ A.T


@pytest.mark.parametrize("mu", [0.0, 1e-3])
def test_rank_deficient_neighbourhood_keeps_prior_on_unexcited_directions(mu):
    rng = np.random.default_rng(7)
    A = rng.normal(size=(27, 6))
    J_prior = A + rng.normal(size=A.shape)
    u = rng.normal(size=6)
    u /= np.linalg.norm(u)
    dq, ds = _line_samples(rng, A, u)
    J, diag = solve_jacobian_lstsq(dq, ds, J_prior=J_prior, regularization=mu)
    assert diag.rank == 1 and diag.condition == np.inf
    # unexcited directions: exactly the prior, whatever mu
    V = np.linalg.svd(u[None, :])[2][1:].T  # (6, 5) orthonormal complement of u
    np.testing.assert_allclose(J @ V, J_prior @ V, atol=1e-12)
    # excited direction: exact with mu = 0, shrunk by sigma^2 / (sigma^2 + mu) otherwise
    sigma2 = diag.singular_values[0] ** 2
    shrink = sigma2 / (sigma2 + mu)
    np.testing.assert_allclose(J @ u, J_prior @ u + shrink * (A @ u - J_prior @ u), atol=1e-10)
    if mu == 0.0:
        np.testing.assert_allclose(J @ u, A @ u, atol=1e-10)
    # without a prior the minimum-norm L2 answer loses the unexcited directions
    J_noprior, _ = solve_jacobian_lstsq(dq, ds)
    assert np.linalg.norm(J_noprior @ V) < 1e-10 < np.linalg.norm(J_prior @ V)


def test_weights_and_diagnostics():
    rng = np.random.default_rng(8)
    A = rng.normal(size=(12, 6))
    dq = rng.normal(size=(20, 6))
    ds = dq @ A.T
    ds[:3] += 100.0
    w = np.r_[np.zeros(3), np.ones(17)]
    J, diag = solve_jacobian_lstsq(dq, ds, weights=w)
    np.testing.assert_allclose(J, A, atol=1e-10)
    assert diag.n_samples == 17
    # fewer samples than joints: rank K, zero-padded singular values, prior kept elsewhere
    J, diag = solve_jacobian_lstsq(dq[:2], ds[3:5] * 0 + dq[:2] @ A.T, J_prior=np.zeros((12, 6)))
    assert diag.rank == 2 and np.count_nonzero(diag.singular_values) == 2
    # no samples at all: the prior
    J, diag = solve_jacobian_lstsq(np.empty((0, 6)), np.empty((0, 12)), J_prior=A)
    np.testing.assert_array_equal(J, A)
    assert diag.n_samples == 0 and diag.rank == 0


def test_lstsq_shape_errors_name_expected_shape():
    with pytest.raises(ValueError, match=r"ds must have shape \(5, M\)"):
        solve_jacobian_lstsq(np.zeros((5, 6)), np.zeros((4, 12)))
    with pytest.raises(ValueError, match=r"J_prior must have shape \(12, 6\), got \(6, 12\)"):
        solve_jacobian_lstsq(np.zeros((5, 6)), np.zeros((5, 12)), J_prior=np.zeros((6, 12)))
    with pytest.raises(ValueError, match=r"weights must have shape \(5,\), got \(4,\)"):
        solve_jacobian_lstsq(np.zeros((5, 6)), np.zeros((5, 12)), weights=np.ones(4))
    with pytest.raises(ValueError, match=r"q_c must have shape \(6,\), got \(5,\)"):
        neighbourhood_differences(np.zeros(5), np.zeros(12), np.zeros((3, 6)), np.zeros((3, 12)))
