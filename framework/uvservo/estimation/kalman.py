"""Kalman-filter Jacobian estimation, random-walk model.

State ``x = vec(J)`` row-major (``M n``), ``x' = x + w`` with
``w ~ N(0, q I)``; measurement ``z = ds = H x + v`` with
``H = I_M kron dq^T`` (``(M, M n)``, changes every step) and
``v ~ N(0, r I_M)``.

With an isotropic initial covariance ``P0 = p0 I`` the covariance stays
``I_M kron P`` for an ``(n, n)`` block ``P`` shared by every row of ``J``
(each row of J is an independent regression on the same regressor ``dq``).
:func:`kalman_jacobian_update` uses that structure: ``O(M n + n^2)`` per
step instead of ``O((M n)^3)``, with exactly the full filter's result. It is
the step of the ``kalman`` estimator component; :func:`kalman_measurement_matrix`
serves its literal full-covariance reference filter.
"""

from __future__ import annotations

import numpy as np

from uvservo.estimation.checks import as_update_inputs

__all__ = ["kalman_measurement_matrix", "kalman_jacobian_update"]


def kalman_measurement_matrix(dq: np.ndarray, n_features: int) -> np.ndarray:
    """``H = I_M kron dq^T``, shape ``(M, M n)``: ``H vec(J) = J dq`` for row-major ``vec``."""
    dq = np.asarray(dq, dtype=float)
    if dq.ndim != 1:
        raise ValueError(f"kalman_measurement_matrix: dq must have shape (n,), got {dq.shape}")
    return np.kron(np.eye(int(n_features)), dq[None, :])


def kalman_jacobian_update(
    J: np.ndarray,
    P: np.ndarray,
    dq: np.ndarray,
    ds: np.ndarray,
    process_variance: float,
    measurement_variance: float,
    *,
    min_step: float = 1e-12,
) -> tuple[np.ndarray, np.ndarray]:
    """One predict + update of the shared-covariance Jacobian Kalman filter.

    Predict ``P <- P + q I``; then ``S = dq^T P dq + r``,
    ``k = P dq / S``, ``J' = J + (ds - J dq) k^T`` and the Joseph form
    ``P' = (I - k dq^T) P (I - k dq^T)^T + r k k^T``.

    Parameters
    ----------
    J : (M, n) array
        State mean.
    P : (n, n) array
        Covariance block shared by every row of ``J`` ((feature/rad)^2).
    dq : (n,) array, radians
    ds : (M,) array
    process_variance : float
        ``q >= 0``, random-walk variance of each entry of J per step.
    measurement_variance : float
        ``r > 0``, variance of each feature difference.
    min_step : float, radians
        Steps with ``||dq|| <= min_step`` return ``(J, P)`` unchanged.

    Returns
    -------
    J : (M, n) array
    P : (n, n) array
    """
    J, P, dq, ds = as_update_inputs(J, P, dq, ds, "kalman_jacobian_update")
    M, n = J.shape
    if not process_variance >= 0:
        raise ValueError(f"kalman_jacobian_update: process_variance must be >= 0, got {process_variance}")
    if not measurement_variance > 0:
        raise ValueError(f"kalman_jacobian_update: measurement_variance must be > 0, got {measurement_variance}")
    if float(dq @ dq) <= min_step * min_step:
        return J.copy(), P.copy()
    # the arithmetic of P + q I, I - k dq^T and 0.5 (P' + P'^T), with fewer temporaries
    P = P.copy()
    P.reshape(-1)[:: n + 1] += process_variance
    Pdq = P @ dq
    S = float(dq @ Pdq) + measurement_variance
    k = Pdq / S
    J_new = J + (ds - J @ dq)[:, None] * k
    A = k[:, None] * -dq
    A.reshape(-1)[:: n + 1] += 1.0
    P_new = A @ P @ A.T + measurement_variance * (k[:, None] * k)
    P_new += P_new.T
    P_new *= 0.5
    return J_new, P_new
