"""Rank-one (Broyden) Jacobian update (Jägersand; Hosoda & Asada)."""

from __future__ import annotations

import numpy as np

from uvservo.estimation.checks import as_vector

__all__ = ["broyden_update", "broyden_update_unchecked"]


def broyden_update(
    J: np.ndarray,
    dq: np.ndarray,
    ds: np.ndarray,
    alpha: float = 1.0,
    *,
    min_step: float = 1e-12,
) -> np.ndarray:
    """Broyden's rank-one secant update ``J + alpha (ds - J dq) dq^T / (dq^T dq)``.

    With ``alpha = 1`` the result satisfies the secant condition
    ``J' dq = ds`` and leaves ``J`` unchanged on directions orthogonal to
    ``dq``.

    Parameters
    ----------
    J : (M, n) array
        Current estimate.
    dq : (n,) array, radians
        Joint displacement between two samples.
    ds : (M,) array
        Feature displacement between the same samples.
    alpha : float
        Step in ``(0, 2)``; ``1`` is the classic update.
    min_step : float, radians
        Steps with ``||dq|| <= min_step`` carry no usable information and
        return ``J`` unchanged (avoids dividing by ~0).

    Returns
    -------
    J : (M, n) array
        A new array; the input is not modified.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        raise ValueError(f"broyden_update: J must have shape (M, n), got {J.shape}")
    M, n = J.shape
    dq = as_vector(dq, n, "dq", "broyden_update")
    ds = as_vector(ds, M, "ds", "broyden_update")
    if not 0.0 < alpha < 2.0:
        raise ValueError(f"broyden_update: alpha must be in (0, 2), got {alpha}")
    return broyden_update_unchecked(J, dq, ds, alpha, min_step)


def broyden_update_unchecked(J: np.ndarray, dq: np.ndarray, ds: np.ndarray, alpha: float, min_step: float) -> np.ndarray:
    """:func:`broyden_update` without its checks: ``J (M, n)``, ``dq (n,)``, ``ds (M,)`` finite float arrays,
    ``0 < alpha < 2`` (the estimator components check their samples as they arrive)."""
    norm2 = float(dq @ dq)
    if norm2 <= min_step * min_step:
        return J.copy()
    return J + (alpha / norm2) * np.outer(ds - J @ dq, dq)


