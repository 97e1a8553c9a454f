"""Local least-squares Jacobian fit, paper eq. 6 with the L2 cost.

``J(q_c) = argmin_J sum_k w_k ||ds_k - J dq_k||^2 + mu ||J - J_prior||_F^2``
over the samples of a joint-space neighbourhood, ``dq_k = q_c - q_k``,
``ds_k = s_c - s_k``.

The fit is solved for the correction ``D = J - J_prior`` through one SVD of
the (weighted) ``dq`` matrix or, with ``mu > 0`` large enough against
``dq^T dq`` (at least 1e-8 of its trace) and ``dq^T dq + mu I`` well
conditioned, through the ``(n, n)`` regularised normal equations
``(dq^T dq + mu I) D^T = dq^T (ds - dq J_prior^T)`` by Cholesky: the same
answer to round-off. The SVD comes first, as the diagnostics need its
singular values in any case; they also tell when the normal equations
cannot pass their conditioning test, which is then not tried. Samples taken along a path do not span joint
space, so the neighbourhood is often rank-deficient: then ``D`` is zero on
every direction the samples do not excite (``J`` keeps the prior there) and,
with ``mu = 0``, the fit is exact along the excited directions (the
minimum-norm correction); ``mu > 0`` shrinks the correction along weakly
excited directions by ``sigma^2 / (sigma^2 + mu)``.

The public functions check their inputs; the estimator components, which
check ``q`` and ``s`` once per step, call the unchecked kernel underneath
them, :func:`solve_jacobian_lstsq_unchecked`.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import blas, lapack

from uvservo.estimation.checks import as_fit_inputs, as_matrix, as_sample_rows, as_vector

__all__ = ["LstsqDiagnostics", "neighbourhood_differences", "solve_jacobian_lstsq", "solve_jacobian_lstsq_unchecked"]


class LstsqDiagnostics:
    """What a local fit saw (read-only).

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
        Weighted RMS of ``||ds_k - J dq_k - c||`` over the samples. A fit
        that did not compute it (an estimator's fast path, which never
        reads it) computes it when first read, from the samples it kept.
    offset : (M,) array or None
        Fitted intercept ``c`` (``fit_offset=True`` only).
    """

    __slots__ = ("_n_samples", "_singular_values", "_condition", "_rank", "_residual_rms", "_offset", "_residual_of")

    def __init__(self, n_samples, singular_values, condition, rank, residual_rms, offset=None, residual_of=None):
        self._n_samples, self._singular_values, self._condition, self._rank = n_samples, singular_values, condition, rank
        self._residual_rms, self._offset = residual_rms, offset
        #: ``(ds_fit, dq_fit, J, w, wsum)`` when residual_rms is computed on first read
        self._residual_of = residual_of

    n_samples = property(lambda self: self._n_samples)
    singular_values = property(lambda self: self._singular_values)
    condition = property(lambda self: self._condition)
    rank = property(lambda self: self._rank)
    offset = property(lambda self: self._offset)

    @property
    def residual_rms(self) -> float:
        if self._residual_of is not None:
            ds_fit, dq_fit, J, w, wsum = self._residual_of
            self._residual_rms = _residual_rms(_minus_map(ds_fit, dq_fit, J), w, wsum)
            self._residual_of = None
        return self._residual_rms

    def __repr__(self) -> str:
        return (
            f"LstsqDiagnostics(n_samples={self.n_samples}, singular_values={self.singular_values!r}, "
            f"condition={self.condition!r}, rank={self.rank}, residual_rms={self.residual_rms!r}, offset={self.offset!r})"
        )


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
    dq, ds, J0, mu = as_fit_inputs(dq, ds, J_prior, regularization, "solve_jacobian_lstsq")
    w = None if weights is None else as_vector(weights, dq.shape[0], "weights", "solve_jacobian_lstsq")
    if w is not None and np.any(w < 0):
        raise ValueError("solve_jacobian_lstsq: weights must be nonnegative")
    return solve_jacobian_lstsq_unchecked(dq, ds, w, J0, mu, bool(fit_offset), float(rcond))


# ---------------------------------------------------------------- unchecked kernels
#
# Under solve_jacobian_lstsq, the IRLS of robust.py and the estimator
# components. Inputs are finite float arrays of matching shapes; ``w`` None
# means unit weights (and skips every multiplication by them).


def _centre(dq, ds, w, fit_offset):
    """``dq_fit, ds_fit, mean_q, mean_s``: the (weighted-)mean-centred samples when ``fit_offset``."""
    if not fit_offset or dq.shape[0] == 0:
        return dq, ds, None, None
    if w is None:
        mean_q = dq.sum(axis=0) / dq.shape[0]
        mean_s = ds.sum(axis=0) / dq.shape[0]
    else:
        wsum = float(w.sum())
        if not wsum > 0:
            return dq, ds, None, None
        mean_q = (w @ dq) / wsum
        mean_s = (w @ ds) / wsum
    return dq - mean_q, ds - mean_s, mean_q, mean_s


def _svd(A):
    """Thin SVD ``A = U diag(sigma) Vt`` of a ``(K, n)`` array: ``Ut (r, K)``, ``sigma (r,)``, ``V (n, r)``."""
    # LAPACK on A^T (Fortran-ordered view, no copy) and without numpy.linalg's per-call
    # overhead, which dominates at these sizes: A^T = V diag(sigma) U^T
    V, sigma, Ut, info = lapack.dgesdd(A.T, full_matrices=0)
    if info != 0:
        U, sigma, Vt = np.linalg.svd(A, full_matrices=False)  # raises LinAlgError if it fails too
        return U.T, sigma, Vt.T
    return Ut, sigma, V


def _singular_values(A):
    """Singular values ``(min(K, n),)`` of a ``(K, n)`` array, descending."""
    if A.shape[0] == 0:
        return np.zeros(0)
    # the tall (K, n) problem (its Fortran copy is cheap) runs faster than the wide transpose
    _, sigma, _, info = lapack.dgesvd(A, compute_uv=0)
    if info != 0:
        return np.linalg.svd(A, compute_uv=False)
    return sigma


def _svd_correction(A, B, regularization, rcond):
    """``D (n, M)`` minimising ``||B - A D||_F^2 + mu ||D||_F^2`` (minimum-norm for ``mu = 0``), and ``sigma``."""
    Ut, sigma, V = _svd(A)
    return _correction_from_svd(Ut, sigma, V, B, regularization, rcond), sigma


def _correction_from_svd(Ut, sigma, V, B, regularization, rcond):
    """The correction of :func:`_svd_correction` from the thin SVD ``A = Ut^T diag(sigma) V^T``."""
    if regularization > 0:
        f = sigma / (sigma * sigma + regularization)
    else:
        smax = float(sigma[0]) if sigma.size else 0.0
        keep = sigma > rcond * smax if smax > 0 else np.zeros_like(sigma, dtype=bool)
        f = np.where(keep, 1.0 / np.where(keep, sigma, 1.0), 0.0)
    return (V * f) @ (Ut @ B)


#: The regularised normal equations are solved by Cholesky only when ``mu`` is at
#: least this fraction of ``trace(A^T A)``, and only when the factor proves their
#: condition number at most ``_NORMAL_EQUATIONS_MAX_CONDITION``: their result then
#: differs from the SVD's by ~1e-12 relative at most (measured: ~1e-13). Worse
#: conditioned systems (e.g. samples along a path, which excite few directions)
#: go through the SVD, which keeps the unexcited directions on the prior to ~1e-14.
_NORMAL_EQUATIONS_MIN_RELATIVE_MU = 1e-8
_NORMAL_EQUATIONS_MAX_CONDITION = 1e4


@functools.lru_cache(maxsize=8)
def _identity(n):
    return np.eye(n)


def _normal_correction(A, B, regularization):
    """As :func:`_svd_correction` for ``mu > 0``, through the ``(n, n)`` normal equations.

    ``(A^T A + mu I) D = A^T B`` by Cholesky; None when that is not numerically
    safe (``mu`` too small against ``A^T A``, or the factorisation fails).
    """
    # BLAS and LAPACK directly, on transposed (Fortran-ordered) views: no copies, and
    # none of numpy's per-call overhead, which dominates at n = 6
    if not regularization >= _NORMAL_EQUATIONS_MIN_RELATIVE_MU * float(blas.dnrm2(A.ravel())) ** 2:
        return None  # trace(A^T A) = ||A||_F^2
    At = A.T
    G = blas.dsyrk(1.0, At, beta=1.0, c=regularization * _identity(At.shape[0]), overwrite_c=1)
    R, info = lapack.dpotrf(G, lower=0, clean=1, overwrite_a=1)
    if info != 0:
        return None
    Rinv, info = lapack.dtrtri(R, lower=0)
    # cond(G) = cond(R)^2 <= (||R||_F ||R^-1||_F)^2
    if info != 0 or not (
        float(blas.dnrm2(R.ravel(order="K"))) * float(blas.dnrm2(Rinv.ravel(order="K")))
        <= math.sqrt(_NORMAL_EQUATIONS_MAX_CONDITION)
    ):
        return None
    D, info = lapack.dpotrs(R, blas.dgemm(1.0, At, B.T, trans_b=1), lower=0, overwrite_b=1)
    return D if info == 0 else None


def _normal_equations_may_pass(sigma, n, regularization):
    """False when the condition test of :func:`_normal_correction` surely fails for ``A`` with singular values ``sigma``.

    That test bounds ``||R||_F ||R^-1||_F``, which is at least ``cond_2(R) =
    sqrt((sigma_max^2 + mu) / (sigma_min^2 + mu))`` (``sigma_min = 0`` when
    ``A`` has fewer than ``n`` singular values); a margin keeps rounding from
    deciding.
    """
    if not sigma.size:
        return True
    smin = float(sigma[-1]) if sigma.size == n else 0.0
    smax = float(sigma[0])
    cond_G = (smax * smax + regularization) / (smin * smin + regularization)  # of A^T A + mu I
    return cond_G <= _NORMAL_EQUATIONS_MAX_CONDITION * (1.0 + 1e-6)


def _minus_map(ds, dq, J):
    """``ds - dq J^T (K, M)`` in one BLAS call (a C-ordered view of its Fortran result)."""
    if 0 in dq.shape or 0 in J.shape:
        return ds - dq @ J.T  # the wrappers reject empty operands
    return blas.dgemm(-1.0, J.T, dq.T, beta=1.0, c=ds.T, trans_a=1).T


def _residual_rms(resid, w, wsum):
    """The weighted RMS of the residual rows ``resid (K, M)``."""
    if wsum > 0:
        if w is None:
            return float(blas.dnrm2(resid.ravel())) / math.sqrt(wsum)
        return math.sqrt(float(w @ np.einsum("km,km->k", resid, resid)) / wsum)
    return 0.0


def _diagnostics(sigma, n, K_used, resid, w, wsum, rcond, offset, residual_of=None):
    """:class:`LstsqDiagnostics` from the singular values ``sigma`` (descending) and the residuals
    (``resid`` None: from ``residual_of``, when first read)."""
    if sigma.size == n:
        sv = sigma
    else:
        sv = np.zeros(n)
        sv[: sigma.size] = sigma
    smax = float(sv[0]) if n else 0.0
    if smax > 0:
        cut = rcond * smax
        # descending: full rank unless the smallest is at or below the cutoff
        rank = n if float(sv[-1]) > cut else sum(1 for x in sv.tolist() if x > cut)
    else:
        rank = 0
    condition = smax / float(sv[-1]) if rank == n else float("inf")
    rms = None if resid is None else _residual_rms(resid, w, wsum)
    # positional: the keyword form costs a third more, at every step
    return LstsqDiagnostics(K_used, sv, condition, rank, rms, offset, residual_of)


def solve_jacobian_lstsq_unchecked(
    dq: np.ndarray,
    ds: np.ndarray,
    weights: np.ndarray | None,
    J_prior: np.ndarray,
    regularization: float,
    fit_offset: bool,
    rcond: float = 1e-10,
    previous: LstsqDiagnostics | None = None,
    lazy_residual: bool = False,
) -> tuple[np.ndarray, LstsqDiagnostics]:
    """:func:`solve_jacobian_lstsq` without its input checks: the fast path.

    For callers that check their samples once (the estimator components
    check ``q`` and ``s`` as they arrive) and fit at every servo step. The
    arguments are those of :func:`solve_jacobian_lstsq`, positional, with no
    defaults filled in and nothing checked: a violated precondition gives a
    wrong result or a numpy/LAPACK error, not a message naming it.

    Parameters
    ----------
    dq : (K, n) float ndarray, radians
        Finite; ``K`` may be 0 (then ``J`` is a copy of ``J_prior``).
    ds : (K, M) float ndarray
        Finite, as many rows as ``dq``.
    weights : (K,) float ndarray or None
        Nonnegative; None means unit weights (and is faster than ones).
    J_prior : (M, n) float ndarray
        Finite; pass zeros for no prior.
    regularization : float, rad^2
        Finite, ``>= 0``.
    fit_offset : bool
    rcond : float
        As in :func:`solve_jacobian_lstsq`.
    previous : LstsqDiagnostics, optional
        Of the caller's previous fit: which solver to try first (the result
        does not depend on it beyond round-off).
    lazy_residual : bool
        Compute ``residual_rms`` only when it is first read, from ``dq``,
        ``ds`` and ``J`` kept by reference: for a caller that owns those
        arrays and does not modify them afterwards.

    Returns
    -------
    J : (M, n) ndarray
        A new array; no argument is modified.
    diagnostics : LstsqDiagnostics
    """
    w, J0 = weights, J_prior
    K, n = dq.shape
    dq_fit, ds_fit, mean_q, mean_s = _centre(dq, ds, w, fit_offset)
    if w is None:
        A = dq_fit
        B = _minus_map(ds_fit, dq_fit, J0)
        wsum = float(K)
        K_used = K
    else:
        sw = np.sqrt(w)[:, None]
        A = sw * dq_fit
        B = sw * (ds_fit - dq_fit @ J0.T)
        wsum = float(w.sum())
        K_used = int(np.count_nonzero(w))
    if K > 0:
        # the diagnostics need the singular values in any case. The correction comes from the small
        # normal equations when they are safe, else from the SVD. When the previous fit suggests they
        # will be safe, they are tried first (and the singular values alone computed); else the SVD
        # comes first, and the normal equations are tried only if its singular values leave them a
        # chance to pass their test. Either order takes the same path.
        correction = None
        if regularization > 0 and previous is not None and _normal_equations_may_pass(
            previous.singular_values, n, regularization
        ):
            correction = _normal_correction(A, B, regularization)
            if correction is not None:
                sigma = _singular_values(A)
            else:
                correction, sigma = _svd_correction(A, B, regularization, rcond)
        else:
            Ut, sigma, V = _svd(A)
            if regularization > 0 and _normal_equations_may_pass(sigma, n, regularization):
                correction = _normal_correction(A, B, regularization)
            if correction is None:
                correction = _correction_from_svd(Ut, sigma, V, B, regularization, rcond)
        J = J0 + correction.T
    else:
        sigma = np.zeros(0)
        J = J0.copy()
    offset = mean_s - J @ mean_q if mean_q is not None else None
    if lazy_residual:
        return J, _diagnostics(sigma, n, K_used, None, w, wsum, rcond, offset, (ds_fit, dq_fit, J, w, wsum))
    return J, _diagnostics(sigma, n, K_used, _minus_map(ds_fit, dq_fit, J), w, wsum, rcond, offset)
