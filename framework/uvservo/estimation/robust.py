"""Robust local Jacobian fit, paper eq. 6 with an M-estimator cost.

Solved by iteratively reweighted least squares (IRLS) over the per-sample
residual norms ``e_k = ||ds_k - J dq_k - c||``: a whole sample is an inlier
or an outlier, not single feature components. The residual scale is the
MAD of the residual norms about zero, ``1.4826 median_k e_k`` (norms of
zero-mean residuals are centred at 0), re-estimated every iteration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from uvservo.estimation.checks import as_matrix, as_sample_rows
from uvservo.estimation.least_squares import LstsqDiagnostics, solve_jacobian_lstsq

__all__ = [
    "HUBER_TUNING",
    "TUKEY_TUNING",
    "huber_weights",
    "tukey_weights",
    "mad_scale",
    "RobustDiagnostics",
    "solve_jacobian_irls",
]

#: 95 % efficiency at the Gaussian, in units of the residual scale
HUBER_TUNING = 1.345
#: 95 % efficiency at the Gaussian, in units of the residual scale
TUKEY_TUNING = 4.685

_MAD_TO_SIGMA = 1.4826


def huber_weights(u: np.ndarray, c: float = HUBER_TUNING) -> np.ndarray:
    """Huber IRLS weights ``min(1, c / |u|)`` of standardised residuals ``u (K,)``."""
    a = np.abs(np.asarray(u, dtype=float))
    if not c > 0:
        raise ValueError(f"huber_weights: c must be > 0, got {c}")
    return np.where(a <= c, 1.0, c / np.maximum(a, c))


def tukey_weights(u: np.ndarray, c: float = TUKEY_TUNING) -> np.ndarray:
    """Tukey bisquare IRLS weights ``(1 - (u/c)^2)^2`` for ``|u| < c``, else 0."""
    u = np.asarray(u, dtype=float)
    if not c > 0:
        raise ValueError(f"tukey_weights: c must be > 0, got {c}")
    t = np.clip(1.0 - (u / c) ** 2, 0.0, None)
    return t * t


def mad_scale(residual_norms: np.ndarray, min_scale: float = 0.0) -> float:
    """Robust scale ``max(1.4826 median |e_k|, min_scale)`` of residual norms ``e (K,)``."""
    e = np.abs(np.asarray(residual_norms, dtype=float))
    if e.size == 0:
        return float(min_scale)
    return max(_MAD_TO_SIGMA * float(np.median(e)), float(min_scale))


_WEIGHTS = {"huber": (huber_weights, HUBER_TUNING), "tukey": (tukey_weights, TUKEY_TUNING)}


@dataclass(frozen=True)
class RobustDiagnostics:
    """What an IRLS fit did.

    Attributes
    ----------
    fit : LstsqDiagnostics
        Of the final weighted least-squares solve.
    weights : (K,) array
        Final sample weights in ``[0, 1]``; ~0 marks an outlier.
    scale : float
        Final residual scale (feature units).
    iterations : int
        IRLS iterations run (all stages).
    converged : bool
        Whether the last stage met the tolerance.
    """

    fit: LstsqDiagnostics
    weights: np.ndarray
    scale: float
    iterations: int
    converged: bool

    @property
    def condition(self) -> float:
        """Condition number of the weighted samples (``fit.condition``)."""
        return self.fit.condition


def _residual_norms(dq, ds, J, offset):
    r = ds - dq @ J.T
    if offset is not None:
        r = r - offset
    return np.sqrt(np.einsum("km,km->k", r, r))


def solve_jacobian_irls(
    dq: np.ndarray,
    ds: np.ndarray,
    *,
    loss: Literal["huber", "tukey"] = "huber",
    tuning_constant: float | None = None,
    max_iterations: int = 20,
    tol: float = 1e-9,
    J_init: np.ndarray | None = None,
    J_prior: np.ndarray | None = None,
    regularization: float = 0.0,
    fit_offset: bool = False,
    min_scale: float | None = None,
    max_scale: float | None = None,
) -> tuple[np.ndarray, RobustDiagnostics]:
    """M-estimator Jacobian by IRLS, with the same prior regularisation as L2.

    Tukey's bisquare is not convex: its iterations start from ``J_init``
    when given (e.g. the previous estimate), else from a converged Huber
    fit started from the L2 fit.

    Parameters
    ----------
    dq : (K, n) array, radians
    ds : (K, M) array
    loss : {"huber", "tukey"}
    tuning_constant : float, optional
        In units of the residual scale; default 1.345 (Huber), 4.685 (Tukey).
    max_iterations : int
        Per stage.
    tol : float
        Stop when ``||J_new - J||_F <= tol (1 + ||J||_F)``.
    J_init : (M, n) array, optional
        Start (default: the L2 fit).
    J_prior, regularization, fit_offset
        As in :func:`~uvservo.estimation.least_squares.solve_jacobian_lstsq`.
    min_scale : float, optional
        Floor on the residual scale (feature units); default
        ``1e-9 median_k ||ds_k||``, so exact inliers do not divide by zero.
    max_scale : float, optional
        Cap on the residual scale (feature units). The MAD breaks down when
        half the samples are outliers, which small neighbourhoods meet by
        chance; a cap from an earlier fit (e.g. a few times its scale) keeps
        rejecting them. Raised to ``min_scale`` if below it.

    Returns
    -------
    J : (M, n) array
    diagnostics : RobustDiagnostics
    """
    dq, ds = as_sample_rows(dq, ds, "solve_jacobian_irls")
    K, n = dq.shape
    M = ds.shape[1]
    if loss not in _WEIGHTS:
        raise ValueError(f"solve_jacobian_irls: loss must be one of {sorted(_WEIGHTS)}, got {loss!r}")
    if max_iterations < 1:
        raise ValueError(f"solve_jacobian_irls: max_iterations must be >= 1, got {max_iterations}")
    if tuning_constant is not None and not tuning_constant > 0:
        raise ValueError(f"solve_jacobian_irls: tuning_constant must be > 0, got {tuning_constant}")
    if min_scale is None:
        norms = np.sqrt(np.einsum("km,km->k", ds, ds))
        min_scale = 1e-9 * float(np.median(norms)) if K else 0.0
        min_scale = max(min_scale, 1e-300)
    common = dict(J_prior=J_prior, regularization=regularization, fit_offset=fit_offset)

    if J_init is None:
        J, fit = solve_jacobian_lstsq(dq, ds, **common)
        offset = fit.offset
    else:
        J = as_matrix(J_init, (M, n), "J_init", "solve_jacobian_irls").copy()
        offset = np.median(ds - dq @ J.T, axis=0) if (fit_offset and K) else None
        fit = None

    stages = ["huber", "tukey"] if (loss == "tukey" and J_init is None) else [loss]
    w = np.ones(K)
    scale = float(min_scale)
    total = 0
    converged = False
    for stage in stages:
        weight_fn, default_c = _WEIGHTS[stage]
        c = tuning_constant if (tuning_constant is not None and stage == loss) else default_c
        converged = False
        for _ in range(max_iterations):
            total += 1
            e = _residual_norms(dq, ds, J, offset)
            scale = mad_scale(e, min_scale)
            if max_scale is not None:
                scale = min(scale, max(max_scale, min_scale))
            w = weight_fn(e / scale, c)
            if not np.any(w > 0):
                # every sample rejected: nothing to fit, keep the current J
                break
            J_new, fit = solve_jacobian_lstsq(dq, ds, weights=w, **common)
            offset = fit.offset
            step = float(np.linalg.norm(J_new - J))
            J = J_new
            if step <= tol * (1.0 + float(np.linalg.norm(J))):
                converged = True
                break
    if fit is None:
        J, fit = solve_jacobian_lstsq(dq, ds, weights=w, **common)
    return J, RobustDiagnostics(fit=fit, weights=w, scale=scale, iterations=total, converged=converged)
