"""M-estimator fit (IRLS) with 30 % outlier samples."""

import numpy as np
import pytest

from uvservo.estimation import (
    huber_weights,
    mad_scale,
    solve_jacobian_irls,
    solve_jacobian_lstsq,
    tukey_weights,
)


def test_weight_functions():
    u = np.array([0.0, 1.0, 1.345, 2.69, -5.0, 10.0])
    np.testing.assert_allclose(huber_weights(u), [1, 1, 1, 0.5, 1.345 / 5, 0.1345])
    w = tukey_weights(u)
    assert w[0] == 1.0 and np.all(np.diff(w[:4]) < 0) and w[-1] == 0.0
    assert tukey_weights(np.array([4.685]))[0] == 0.0
    assert mad_scale(np.array([1.0, 2.0, 3.0])) == pytest.approx(1.4826 * 2)
    assert mad_scale(np.zeros(4), min_scale=1e-6) == 1e-6
    with pytest.raises(ValueError, match="c must be > 0"):
        huber_weights(u, 0.0)


def _corrupted(seed, M, K=80, fraction=0.3):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(M, 6))
    dq = rng.normal(size=(K, 6)) * 0.05
    ds = dq @ A.T + 1e-6 * rng.normal(size=(K, M))
    bad = rng.permutation(K)[: int(fraction * K)]
    ds[bad] += rng.normal(size=(bad.size, M)) * 2.0
    return A, dq, ds, bad


@pytest.mark.parametrize("M", [27, 12])
@pytest.mark.parametrize("fit_offset", [False, True])
def test_tukey_ignores_30_percent_outliers_and_l2_does_not(M, fit_offset):
    A, dq, ds, bad = _corrupted(M, M)
    J_l2, _ = solve_jacobian_lstsq(dq, ds, fit_offset=fit_offset)
    J_rob, diag = solve_jacobian_irls(dq, ds, loss="tukey", fit_offset=fit_offset)
    err_l2 = np.abs(J_l2 - A).max()
    err_rob = np.abs(J_rob - A).max()
    assert err_rob < 1e-4
    assert err_l2 > 1.0  # visibly corrupted
    assert err_l2 > 1e4 * err_rob
    assert diag.converged and np.all(diag.weights[bad] == 0.0)
    good = np.setdiff1d(np.arange(len(dq)), bad)
    assert diag.weights[good].min() > 0.5


def test_huber_bounds_outlier_influence():
    A, dq, ds, bad = _corrupted(5, 27)
    J_l2, _ = solve_jacobian_lstsq(dq, ds)
    J_hub, diag = solve_jacobian_irls(dq, ds, loss="huber", max_iterations=50)
    assert np.abs(J_hub - A).max() < 1e-3 < np.abs(J_l2 - A).max()
    assert diag.weights[bad].max() < 0.01


def test_irls_keeps_prior_on_unexcited_directions():
    rng = np.random.default_rng(6)
    A = rng.normal(size=(12, 6))
    J_prior = A + rng.normal(size=A.shape)
    u = np.eye(6)[0]
    dq = np.linspace(-0.05, 0.05, 20)[:, None] * u
    ds = dq @ A.T
    ds[::4] += 3.0 * rng.normal(size=(5, 12))
    J, diag = solve_jacobian_irls(dq, ds, loss="tukey", J_init=J_prior, J_prior=J_prior)
    np.testing.assert_allclose(J[:, 1:], J_prior[:, 1:], atol=1e-12)
    np.testing.assert_allclose(J[:, 0], A[:, 0], atol=1e-6)


def test_irls_rejects_bad_arguments():
    with pytest.raises(ValueError, match="loss must be one of"):
        solve_jacobian_irls(np.zeros((3, 2)), np.zeros((3, 2)), loss="cauchy")
    with pytest.raises(ValueError, match=r"J_init must have shape \(2, 2\), got \(3, 3\)"):
        solve_jacobian_irls(np.zeros((3, 2)), np.zeros((3, 2)), J_init=np.zeros((3, 3)))
