"""Local least-squares Jacobian fit, paper eq. 6 with the L2 cost.

``J(q_c) = argmin_J sum_k w_k ||ds_k - J dq_k||^2 + mu ||J - J_prior||_F^2``
over the samples of a joint-space neighbourhood, ``dq_k = q_c - q_k``,
``ds_k = s_c - s_k``.

The fit is solved for the correction ``D = J - J_prior`` through one SVD of
the (weighted) ``dq`` matrix. Samples taken along a path do not span joint
space, so the neighbourhood is often rank-deficient: then ``D`` is zero on
every direction the samples do not excite (``J`` keeps the prior there) and,
with ``mu = 0``, the fit is exact along the excited directions (the
minimum-norm correction); ``mu > 0`` shrinks the correction along weakly
excited directions by ``sigma^2 / (sigma^2 + mu)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uvservo.estimation.checks import as_matrix, as_sample_rows, as_vector

__all__ = ["LstsqDiagnostics", "neighbourhood_differences", "solve_jacobian_lstsq"]


@dataclass(frozen=True)
class LstsqDiagnostics:
    """What a local fit saw.

    Attributes
    ----------
    n_samples : int
        Samples with nonzero weight.
    singular_values : (n,) array, radians
        Of the weighted (and, with an offset, centred) ``dq`` matrix, in
        descending order, zero-padded to ``n``.
    condition : float
        ``sigma_max / sigma_min``; ``inf`` when the samples do not span
        joint space (``rank < n``).
    rank : int
        Singular values above ``rcond * sigma_max``.
    residual_rms : float
        Weighted RMS of ``||ds_k - J dq_k - c||`` over the samples.
    offset : (M,) array or None
        Fitted intercept ``c`` (``fit_offset=True`` only).
    """

    n_samples: int
    singular_values: np.ndarray
    condition: float
    rank: int
    residual_rms: float
    offset: np.ndarray | None = None


def neighbourhood_differences(
    q_c: np.ndarray, s_c: np.ndarray, Q: np.ndarray, S: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Differences to the query sample, eq. 6: ``dq_k = q_c - q_k``, ``ds_k = s_c - s_k``.

    Parameters
    ----------
    q_c : (n,) array, radians
    s_c : (M,) array
    Q : (K, n) array, radians
        Joint positions of the neighbours.
    S : (K, M) array
        Their features.

    Returns
    -------
    dq : (K, n) array, radians
    ds : (K, M) array
    """
    Q, S = as_sample_rows(Q, S, "neighbourhood_differences")
    q_c = as_vector(q_c, Q.shape[1], "q_c", "neighbourhood_differences")
    s_c = as_vector(s_c, S.shape[1], "s_c", "neighbourhood_differences")
    return q_c - Q, s_c - S


def solve_jacobian_lstsq(
    dq: np.ndarray,
    ds: np.ndarray,
    *,
    weights: np.ndarray | None = None,
    J_prior: np.ndarray | None = None,
    regularization: float = 0.0,
    fit_offset: bool = False,
    rcond: float = 1e-10,
) -> tuple[np.ndarray, LstsqDiagnostics]:
    """Weighted, prior-regularised least-squares Jacobian.

    Minimises ``sum_k w_k ||ds_k - J dq_k - c||^2 + mu ||J - J_prior||_F^2``
    with ``c = 0`` unless ``fit_offset``.

    Parameters
    ----------
    dq : (K, n) array, radians
        Joint differences (rows are samples).
    ds : (K, M) array
        Feature differences.
    weights : (K,) array, optional
        Nonnegative sample weights (default 1).
    J_prior : (M, n) array, optional
        Prior estimate kept on unexcited directions (default zeros).
    regularization : float, rad^2
        Tikhonov weight ``mu >= 0`` toward ``J_prior``.
    fit_offset : bool
        Also fit an unregularised intercept ``c (M,)``: an affine fit in
        which the query sample is an ordinary sample (needed when it may be
        an outlier, and for queries away from any sample).
    rcond : float
        Relative cutoff on singular values treated as zero (with ``mu = 0``).

    Returns
    -------
    J : (M, n) array
    diagnostics : LstsqDiagnostics
    """
    dq, ds = as_sample_rows(dq, ds, "solve_jacobian_lstsq")
    K, n = dq.shape
    M = ds.shape[1]
    w = np.ones(K) if weights is None else as_vector(weights, K, "weights", "solve_jacobian_lstsq")
    if np.any(w < 0):
        raise ValueError("solve_jacobian_lstsq: weights must be nonnegative")
    J0 = np.zeros((M, n)) if J_prior is None else as_matrix(J_prior, (M, n), "J_prior", "solve_jacobian_lstsq")
    if not (regularization >= 0 and np.isfinite(regularization)):
        raise ValueError(f"solve_jacobian_lstsq: regularization must be finite and >= 0, got {regularization}")

    wsum = float(w.sum())
    offset = None
    if fit_offset and wsum > 0:
        mean_q = (w @ dq) / wsum
        mean_s = (w @ ds) / wsum
        dq_fit, ds_fit = dq - mean_q, ds - mean_s
    else:
        dq_fit, ds_fit = dq, ds

    sw = np.sqrt(w)[:, None]
    A = sw * dq_fit
    B = sw * (ds_fit - dq_fit @ J0.T)
    sv = np.zeros(n)
    if K > 0:
        U, sigma, Vt = np.linalg.svd(A, full_matrices=False)
        sv[: sigma.size] = sigma
        smax = float(sigma[0]) if sigma.size else 0.0
        if regularization > 0:
            f = sigma / (sigma * sigma + regularization)
        else:
            keep = sigma > rcond * smax if smax > 0 else np.zeros_like(sigma, dtype=bool)
            f = np.where(keep, 1.0 / np.where(keep, sigma, 1.0), 0.0)
        correction = (Vt.T * f) @ (U.T @ B)  # (n, M)
        J = J0 + correction.T
    else:
        smax = 0.0
        J = J0.copy()

    rank = int(np.sum(sv > rcond * smax)) if smax > 0 else 0
    condition = float(sv[0] / sv[-1]) if rank == n else float("inf")
    resid = ds_fit - dq_fit @ J.T
    if fit_offset and wsum > 0:
        offset = mean_s - J @ mean_q
    rms = float(np.sqrt((w @ np.einsum("km,km->k", resid, resid)) / wsum)) if wsum > 0 else 0.0
    diag = LstsqDiagnostics(
        n_samples=int(np.count_nonzero(w)),
        singular_values=sv,
        condition=condition,
        rank=rank,
        residual_rms=rms,
        offset=offset,
    )
    return J, diag
