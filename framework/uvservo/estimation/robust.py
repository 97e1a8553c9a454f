"""Robust local Jacobian fit, paper eq. 6 with an M-estimator cost.

Solved by iteratively reweighted least squares (IRLS) over the per-sample
residual norms ``e_k = ||ds_k - J dq_k - c||``: a whole sample is an inlier
or an outlier, not single feature components. The residual scale is the
MAD of the residual norms about zero, ``1.4826 median_k e_k`` (norms of
zero-mean residuals are centred at 0), re-estimated every iteration.

The iterations solve the weighted fit through the ``(n, n)`` regularised
normal equations when that is numerically safe (see
:mod:`~uvservo.estimation.least_squares`); only the final fit's
diagnostics need the singular values. ``dq``, ``ds - dq J_prior^T`` and
their weighted means are kept side by side in one array, so each iteration
centres them with one product.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from uvservo.estimation.checks import as_fit_inputs, as_matrix, as_sample_rows
from uvservo.estimation.least_squares import (
    LstsqDiagnostics,
    _diagnostics,
    _normal_correction,
    _singular_values,
    _svd_correction,
    solve_jacobian_lstsq_unchecked,
)

__all__ = [
    "HUBER_TUNING",
    "TUKEY_TUNING",
    "huber_weights",
    "tukey_weights",
    "mad_scale",
    "RobustDiagnostics",
    "solve_jacobian_irls",
    "solve_jacobian_irls_unchecked",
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
    return _huber(a, c)


def tukey_weights(u: np.ndarray, c: float = TUKEY_TUNING) -> np.ndarray:
    """Tukey bisquare IRLS weights ``(1 - (u/c)^2)^2`` for ``|u| < c``, else 0."""
    u = np.asarray(u, dtype=float)
    if not c > 0:
        raise ValueError(f"tukey_weights: c must be > 0, got {c}")
    return _tukey(u, c)


def mad_scale(residual_norms: np.ndarray, min_scale: float = 0.0) -> float:
    """Robust scale ``max(1.4826 median |e_k|, min_scale)`` of residual norms ``e (K,)``."""
    e = np.abs(np.asarray(residual_norms, dtype=float))
    if e.size == 0:
        return float(min_scale)
    return max(_MAD_TO_SIGMA * _median(e), float(min_scale))


def _huber(a, c):
    """Huber weights of ``|u|`` (unchecked)."""
    return np.where(a <= c, 1.0, c / np.maximum(a, c))


def _tukey(u, c):
    """Tukey weights of ``u`` (unchecked)."""
    t = u / c
    t *= t
    np.subtract(1.0, t, out=t)
    np.maximum(t, 0.0, out=t)
    t *= t
    return t


def _median(x):
    """``np.median`` of a finite, nonempty 1-D array, without its generic machinery."""
    k = x.size
    h = k // 2
    # the same order statistics; a full sort is the cheaper call for the usual small K
    p = np.sort(x) if k <= 256 else np.partition(x, (h,) if k % 2 else (h - 1, h))
    return float(p[h]) if k % 2 else float((p[h - 1] + p[h]) / 2.0)


def _median_rows(X):
    """``np.median(X, axis=0)`` of a finite ``(K, M)`` array, ``K >= 1``."""
    k = X.shape[0]
    h = k // 2
    if k % 2:
        return np.partition(X, h, axis=0)[h]
    p = np.partition(X, (h - 1, h), axis=0)
    return (p[h - 1] + p[h]) / 2.0


# the kernels take |u| for huber (the residual norms are nonnegative already)
_WEIGHTS = {"huber": (_huber, HUBER_TUNING), "tukey": (_tukey, TUKEY_TUNING)}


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


def _row_norms(r):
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
    dq, ds, J0, mu = as_fit_inputs(dq, ds, J_prior, regularization, "solve_jacobian_irls")
    M, n = J0.shape
    if loss not in _WEIGHTS:
        raise ValueError(f"solve_jacobian_irls: loss must be one of {sorted(_WEIGHTS)}, got {loss!r}")
    if max_iterations < 1:
        raise ValueError(f"solve_jacobian_irls: max_iterations must be >= 1, got {max_iterations}")
    if tuning_constant is not None and not tuning_constant > 0:
        raise ValueError(f"solve_jacobian_irls: tuning_constant must be > 0, got {tuning_constant}")
    if J_init is not None:
        J_init = as_matrix(J_init, (M, n), "J_init", "solve_jacobian_irls")
    return solve_jacobian_irls_unchecked(
        dq, ds, loss, tuning_constant, int(max_iterations), tol, J_init, J0, mu,
        bool(fit_offset), min_scale, max_scale,
    )


def _weighted_fit(DB, n, w, J0, regularization, fit_offset, rcond=1e-10):
    """One IRLS solve, without diagnostics; ``w (K,)`` has a positive entry.

    ``DB = [dq, ds - dq J0^T]`` ``(K, n + M)`` is fixed over the iterations.
    Returns ``J``, the offset (None unless ``fit_offset``), the correction
    ``D = (J - J0)^T (n, M)``, the (weighted-mean-)centred ``DB`` and ``sum w``:
    the residuals of the fit are ``DB_fit[:, n:] - DB_fit[:, :n] D``.
    """
    wsum = float(w.sum())
    if fit_offset:
        mean = (w @ DB) / wsum  # [mean_q, mean_s - J0 mean_q]
        DB_fit = DB - mean
    else:
        DB_fit = DB
    dq_fit = DB_fit[:, :n]
    wcol = w[:, None]
    sw = np.sqrt(wcol)
    A = sw * dq_fit
    B = sw * DB_fit[:, n:]
    D = _normal_correction(A, B, regularization) if regularization > 0 else None
    if D is None:
        D, _ = _svd_correction(A, B, regularization, rcond)
    J = J0 + D.T
    offset = mean[n:] - D.T @ mean[:n] if fit_offset else None  # = mean_s - J mean_q
    return J, offset, D, DB_fit, wsum


def _frobenius(X):
    """``np.linalg.norm(X)``, the same arithmetic without its generic dispatch."""
    x = X.ravel()
    return math.sqrt(float(x @ x))


def solve_jacobian_irls_unchecked(
    dq: np.ndarray,
    ds: np.ndarray,
    loss: Literal["huber", "tukey"],
    tuning_constant: float | None,
    max_iterations: int,
    tol: float,
    J_init: np.ndarray | None,
    J_prior: np.ndarray,
    regularization: float,
    fit_offset: bool,
    min_scale: float | None = None,
    max_scale: float | None = None,
    rcond: float = 1e-10,
) -> tuple[np.ndarray, RobustDiagnostics]:
    """:func:`solve_jacobian_irls` without its input checks: the fast path.

    For callers that check their samples once and fit at every servo step
    (the ``robust`` estimator component). The arguments are those of
    :func:`solve_jacobian_irls`, positional up to ``fit_offset``, with no
    defaults filled in and nothing checked: a violated precondition gives a
    wrong result or a numpy/LAPACK error, not a message naming it.

    Parameters
    ----------
    dq : (K, n) float ndarray, radians
        Finite.
    ds : (K, M) float ndarray
        Finite, as many rows as ``dq``.
    loss : {"huber", "tukey"}
        Anything else raises ``KeyError``.
    tuning_constant : float or None
        ``> 0``; None for the loss's default.
    max_iterations : int
        ``>= 1``, per stage.
    tol : float
    J_init : (M, n) float ndarray or None
        Finite start; None starts from the L2 fit (and, for Tukey, a Huber
        stage). Passing ``J_prior`` itself (the same object) starts from the
        prior and saves one residual evaluation.
    J_prior : (M, n) float ndarray
        Finite; pass zeros for no prior.
    regularization : float, rad^2
        Finite, ``>= 0``.
    fit_offset : bool
    min_scale, max_scale : float or None
        As in :func:`solve_jacobian_irls`.
    rcond : float
        As in :func:`~uvservo.estimation.least_squares.solve_jacobian_lstsq`.

    Returns
    -------
    J : (M, n) ndarray
        A new array; no argument is modified.
    diagnostics : RobustDiagnostics
    """
    J0 = J_prior
    K, n = dq.shape
    if min_scale is None:
        min_scale = 1e-9 * _median(_row_norms(ds)) if K else 0.0
        min_scale = max(min_scale, 1e-300)
    min_scale = float(min_scale)
    DB = np.empty((K, n + ds.shape[1]))
    DB[:, :n] = dq
    B = DB[:, n:]
    np.subtract(ds, dq @ J0.T, out=B)  # ds - dq J0^T

    if J_init is None:
        J, fit = solve_jacobian_lstsq_unchecked(dq, ds, None, J0, regularization, fit_offset, rcond)
        offset = fit.offset
        resid = ds - dq @ J.T
    else:
        J = np.array(J_init, dtype=float, copy=True)
        # the estimator starts from its prior: then the residuals are B already
        resid = B.copy() if J_init is J0 else ds - dq @ J.T
        offset = _median_rows(resid) if (fit_offset and K) else None
        fit = None
    if offset is not None:
        resid -= offset

    stages = ["huber", "tukey"] if (loss == "tukey" and J_init is None) else [loss]
    w = None
    scale = min_scale
    cap = None if max_scale is None else max(max_scale, min_scale)
    last = None  # the last weighted solve, whose diagnostics are reported
    total = 0
    converged = False
    for stage in stages:
        weight_fn, default_c = _WEIGHTS[stage]
        c = tuning_constant if (tuning_constant is not None and stage == loss) else default_c
        converged = False
        for _ in range(max_iterations):
            total += 1
            e = _row_norms(resid)
            scale = max(_MAD_TO_SIGMA * _median(e), min_scale) if K else min_scale
            if cap is not None:
                scale = min(scale, cap)
            w = weight_fn(e / scale, c)
            if not w.any():  # the weights are >= 0
                # every sample rejected: nothing to fit, keep the current J
                break
            J_new, offset, D, DB_fit, wsum = _weighted_fit(DB, n, w, J0, regularization, fit_offset, rcond)
            last = (w, D, DB_fit, wsum, offset)
            # ds - dq J^T - offset, from the centred samples
            resid = DB_fit[:, n:] - DB_fit[:, :n] @ D
            step = _frobenius(J_new - J)
            J = J_new
            if step <= tol * (1.0 + _frobenius(J)):
                converged = True
                break
    if last is not None:
        w_fit, D, DB_fit, wsum, offset_fit = last
        sigma = _singular_values(np.sqrt(w_fit)[:, None] * DB_fit[:, :n])
        fit = _diagnostics(sigma, n, int(np.count_nonzero(w_fit)), resid, w_fit, wsum, rcond, offset_fit)
    elif fit is None:
        J, fit = solve_jacobian_lstsq_unchecked(dq, ds, w, J0, regularization, fit_offset, rcond)
    return J, RobustDiagnostics(fit=fit, weights=w, scale=scale, iterations=total, converged=converged)
