"""Reference Jacobian from orthogonal exploratory motions (paper eq. 7-9)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from uvservo.estimation.checks import as_matrix

__all__ = ["exploratory_jacobian", "jacobian_error"]


def exploratory_jacobian(
    measure: Callable[[np.ndarray], np.ndarray],
    q: np.ndarray,
    delta: float | np.ndarray,
    *,
    central: bool = False,
    s: np.ndarray | None = None,
) -> np.ndarray:
    """Jacobian from one small motion per joint, eq. 7-8.

    Column ``i`` is ``(measure(q + delta_i e_i) - measure(q)) / delta_i``
    (forward differences, as in the paper) or
    ``(measure(q + delta_i e_i) - measure(q - delta_i e_i)) / (2 delta_i)``
    (central differences: error O(delta^2) instead of O(delta), one extra
    motion per joint).

    Parameters
    ----------
    measure : callable
        ``measure(q (n,)) -> s (M,)``, the features observed at joints ``q``.
    q : (n,) array, radians
        Where the Jacobian is measured.
    delta : float or (n,) array, radians
        Exploratory displacement of each joint; nonzero.
    central : bool
        Use central differences.
    s : (M,) array, optional
        ``measure(q)`` if already known (forward differences only).

    Returns
    -------
    J : (M, n) array
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 1 or q.size == 0:
        raise ValueError(f"exploratory_jacobian: q must have shape (n,), got {q.shape}")
    n = q.size
    deltas = np.broadcast_to(np.asarray(delta, dtype=float), (n,)) if np.ndim(delta) == 0 else np.asarray(delta, float)
    if deltas.shape != (n,):
        raise ValueError(f"exploratory_jacobian: delta must be a scalar or have shape ({n},), got {deltas.shape}")
    if not np.all(np.isfinite(deltas)) or np.any(deltas == 0):
        raise ValueError(f"exploratory_jacobian: delta must be finite and nonzero, got {deltas}")

    def _measure(x):
        out = np.asarray(measure(x), dtype=float)
        if out.ndim != 1:
            raise ValueError(f"exploratory_jacobian: measure(q) must return shape (M,), got {out.shape}")
        return out

    base = None
    if not central:
        base = _measure(q) if s is None else np.asarray(s, dtype=float)
    columns = []
    for i in range(n):
        step = np.zeros(n)
        step[i] = deltas[i]
        plus = _measure(q + step)
        if central:
            columns.append((plus - _measure(q - step)) / (2.0 * deltas[i]))
        else:
            if plus.shape != base.shape:
                raise ValueError(
                    f"exploratory_jacobian: measure returned shape {plus.shape} at joint {i}, expected {base.shape}"
                )
            columns.append((plus - base) / deltas[i])
    J = np.stack(columns, axis=1)
    return J


def jacobian_error(J_ref: np.ndarray, J_est: np.ndarray) -> float:
    """Jacobian estimation error ``nu = ||J_ref - J_est||_F``, eq. 9.

    Parameters
    ----------
    J_ref, J_est : (M, n) arrays
        Reference (e.g. exploratory, eq. 8) and estimated Jacobians.
    """
    J_ref = np.asarray(J_ref, dtype=float)
    if J_ref.ndim != 2:
        raise ValueError(f"jacobian_error: J_ref must have shape (M, n), got {J_ref.shape}")
    J_est = as_matrix(J_est, J_ref.shape, "J_est", "jacobian_error", finite=False)
    return float(np.linalg.norm(J_ref - J_est, ord="fro"))
