import numpy as np
import pytest

from uvservo.estimation import exploratory_jacobian, jacobian_error


def _f(q):
    return np.array([np.sin(q[0]) * q[1], np.exp(0.5 * q[2]), q[0] ** 2 + np.cos(q[1] - q[2]), q[1] * q[2] ** 3])


def _df(q):
    return np.array(
        [
            [np.cos(q[0]) * q[1], np.sin(q[0]), 0.0],
            [0.0, 0.0, 0.5 * np.exp(0.5 * q[2])],
            [2 * q[0], -np.sin(q[1] - q[2]), np.sin(q[1] - q[2])],
            [0.0, q[2] ** 3, 3 * q[1] * q[2] ** 2],
        ]
    )


@pytest.mark.parametrize("central", [False, True])
def test_exploratory_jacobian_matches_analytic(central):
    q = np.array([0.3, -0.7, 0.9])
    J = exploratory_jacobian(_f, q, 1e-6, central=central)
    assert J.shape == (4, 3)
    np.testing.assert_allclose(J, _df(q), atol=1e-5 if not central else 1e-8)


def test_central_differences_converge_faster():
    q = np.array([0.3, -0.7, 0.9])
    for delta in (1e-2, 1e-3):
        forward = jacobian_error(_df(q), exploratory_jacobian(_f, q, delta))
        central = jacobian_error(_df(q), exploratory_jacobian(_f, q, delta, central=True))
        assert central < forward / 10
    # forward error is O(delta): a 10x smaller step gives ~10x smaller error
    e2 = jacobian_error(_df(q), exploratory_jacobian(_f, q, 1e-2))
    e3 = jacobian_error(_df(q), exploratory_jacobian(_f, q, 1e-3))
    assert 5 < e2 / e3 < 20


def test_exploratory_jacobian_is_exact_for_linear_maps_and_per_joint_delta():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(27, 6))
    J = exploratory_jacobian(lambda q: A @ q + 1.0, np.zeros(6), np.linspace(1e-3, 6e-3, 6))
    np.testing.assert_allclose(J, A, atol=1e-9)


def test_exploratory_jacobian_rejects_bad_delta():
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        exploratory_jacobian(_f, np.zeros(3), np.ones(2))
    with pytest.raises(ValueError, match="nonzero"):
        exploratory_jacobian(_f, np.zeros(3), 0.0)


def test_jacobian_error_is_frobenius_norm_eq9():
    rng = np.random.default_rng(4)
    J_R, J = rng.normal(size=(2, 12, 6))
    D = J_R - J
    nu = jacobian_error(J_R, J)
    assert nu == pytest.approx(np.sqrt(np.sum(D**2)))
    # eq. 9's diag form equals the Frobenius norm only with the square root of
    # the diagonal (the column norms); as printed it would square them
    assert nu == pytest.approx(np.linalg.norm(np.sqrt(np.diag(D.T @ D))))
    assert jacobian_error(J_R, J_R) == 0.0
    with pytest.raises(ValueError, match=r"J_est must have shape \(12, 6\), got \(6, 12\)"):
        jacobian_error(J_R, J.T)
