"""Recursive least-squares Jacobian update with exponential forgetting.

Hosoda & Asada (1994); Piepmeier, McMurray & Lipkin (2004). ``J`` minimises
``sum_k lambda^(t-k) ||ds_k - J dq_k||^2`` plus a decaying prior term; ``P``
is the ``(n, n)`` inverse of the forgetting-weighted joint excitation
``sum_k lambda^(t-k) dq_k dq_k^T`` (units 1/rad^2), shared by every row of J.
"""

from __future__ import annotations

import numpy as np

from uvservo.estimation.checks import as_update_inputs

__all__ = ["rls_update"]


def rls_update(
    J: np.ndarray,
    P: np.ndarray,
    dq: np.ndarray,
    ds: np.ndarray,
    forgetting: float,
    *,
    min_step: float = 1e-12,
    max_covariance: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One RLS (exponentially weighted Broyden) step.

    ``g = P dq / (lambda + dq^T P dq)``, ``J' = J + (ds - J dq) g^T``,
    ``P' = (P - P dq dq^T P / (lambda + dq^T P dq)) / lambda``.

    Parameters
    ----------
    J : (M, n) array
        Current estimate.
    P : (n, n) array, 1/rad^2
        Current covariance (symmetric positive definite).
    dq : (n,) array, radians
        Joint displacement between two samples.
    ds : (M,) array
        Feature displacement between the same samples.
    forgetting : float
        Forgetting factor ``lambda`` in ``(0, 1]``; 1 = no forgetting.
    min_step : float, radians
        Steps with ``||dq|| <= min_step`` return ``(J, P)`` unchanged.
    max_covariance : float, optional, 1/rad^2
        Clip the eigenvalues of ``P'`` to this bound. Without excitation
        ``P`` grows like ``lambda^-t`` in unexcited directions ("wind-up");
        the clip keeps it finite.

    Returns
    -------
    J : (M, n) array
    P : (n, n) array
        New arrays; the inputs are not modified.
    """
    J, P, dq, ds = as_update_inputs(J, P, dq, ds, "rls_update")
    M, n = J.shape
    if not 0.0 < forgetting <= 1.0:
        raise ValueError(f"rls_update: forgetting must be in (0, 1], got {forgetting}")
    if float(dq @ dq) <= min_step * min_step:
        return J.copy(), P.copy()
    Pdq = P @ dq
    denom = forgetting + float(dq @ Pdq)
    J_new = J + np.outer(ds - J @ dq, Pdq / denom)
    P_new = (P - np.outer(Pdq, Pdq) / denom) / forgetting
    P_new = 0.5 * (P_new + P_new.T)
    if max_covariance is not None and np.trace(P_new) > max_covariance:
        # the trace bounds the largest eigenvalue, so most steps skip the eigh
        w, V = np.linalg.eigh(P_new)
        if w[-1] > max_covariance:
            P_new = (V * np.minimum(w, max_covariance)) @ V.T
    return J_new, P_new
