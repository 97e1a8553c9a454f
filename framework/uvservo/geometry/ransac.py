"""Robust trifocal tensor: RANSAC over six-point samples, then maximum
likelihood ("gold standard", H&Z Alg. 16.3) refinement on the inliers.

The refinement is parametrized by the cameras ``P2, P3`` (``P1 = [I | 0]``)
and, per point, ``X = (u, v, 1, rho)`` in the normalized frame, so the refined
tensor is geometrically valid by construction.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from uvservo.errors import DegenerateGeometryError

from ._linalg import fundamental_raw, homogeneous, trifocal_raw
from .linear import _linear_normalized, _pix, checked_views, design_matrix, normalize_views
from .normalization import normalize_tensor
from .sixpoint import _cameras_sorted, _prepare, _tensor_flat, _tensors
from .transfer import _dehomogenize, _transfer_h
from .trifocal import _cameras, transform_tensor

__all__ = ["trifocal_ransac", "trifocal_refine", "trifocal_point_errors"]


def _errors_from_cameras(P: np.ndarray, h: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Errors ``(k, N)`` in pixels for camera triples ``(k, 3, 3, 4)``."""
    T = _tensor_flat(P.reshape(len(P), 36)).reshape(-1, 3, 3, 3)
    F = fundamental_raw(P[:, 0], P[:, 1])
    return _errors(T, F, h, x)


def _errors(T, F, h, x):
    le = np.einsum("kij,nj->kni", F, h[0])
    epi = np.einsum("kni,ni->kn", le, h[1]) / np.sqrt(le[..., 0] ** 2 + le[..., 1] ** 2)
    y = _dehomogenize(_transfer_h(T, F, h[0], h[1]))
    with np.errstate(invalid="ignore"):
        d2 = ((y - x[2]) ** 2).sum(axis=-1) + epi**2
    e = np.sqrt(d2)
    return np.where(np.isfinite(e), e, np.inf)


def trifocal_point_errors(T, x1, x2, x3) -> np.ndarray:
    """Per-correspondence error used by RANSAC, pixels.

    ``sqrt(d(x2, F21 x1)^2 + |transfer(x1, x2) - x3|^2)``: distance of ``x2``
    from the epipolar line of ``x1``, combined with the transfer error in view 3.

    Parameters
    ----------
    T : (3, 3, 3) array_like
    x1, x2, x3 : (N, 2) array_like

    Returns
    -------
    (N,) ndarray
        Pixels; ``inf`` where the transfer is undefined.
    """
    from ._checks import as_matrix, as_point_views

    T = as_matrix(T, "T", (3, 3, 3))
    pts = as_point_views((x1, x2, x3), ("x1", "x2", "x3"), 1)
    P1, P2, _, _, _ = _cameras(T)
    F = fundamental_raw(P1, P2)
    return _errors(T[None], F[None], homogeneous(pts), pts)[0]


def trifocal_ransac(
    x1,
    x2,
    x3,
    threshold_px: float = 1.0,
    confidence: float = 0.999,
    max_iterations: int = 2000,
    seed=None,
    refine: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """Robust trifocal tensor from N > 6 correspondences with outliers.

    Parameters
    ----------
    x1, x2, x3 : (N, 2) array_like
        Corresponding pixel coordinates, N >= 6.
    threshold_px : float
        Inlier threshold on :func:`trifocal_point_errors`, pixels.
    confidence : float
        Probability in (0, 1) that one all-inlier sample is drawn; sets the
        adaptive number of iterations ``log(1 - p) / log(1 - w^6)``.
    max_iterations : int
        Upper bound on the number of samples.
    seed : int or numpy.random.Generator, optional
        Random source; the result is deterministic for a given seed.
    refine : bool
        Refine on the inliers with :func:`trifocal_refine`.

    Returns
    -------
    T : (3, 3, 3) ndarray
        Unit-norm, geometrically valid tensor in pixel coordinates.
    inliers : (N,) ndarray of bool
        The consensus set: of the best sample, then (with ``refine``) of the
        refined tensor, re-classified against it until it stops growing.

    Raises
    ------
    DegenerateGeometryError
        Bad input, or no sample with six or more inliers.
    """
    if not threshold_px > 0:
        raise DegenerateGeometryError(f"threshold_px must be > 0; got {threshold_px}.")
    if not 0.0 < confidence < 1.0:
        raise DegenerateGeometryError(f"confidence must be in (0, 1); got {confidence}.")
    pts = checked_views(x1, x2, x3, 6)
    n = pts.shape[1]
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    h = homogeneous(pts)
    best_count, best_mask, best_err = 0, None, math.inf
    needed, it = max_iterations, 0
    while it < min(needed, max_iterations):
        it += 1
        sample = rng.choice(n, 6, replace=False)
        try:
            P = _cameras_sorted(_prepare(*pts[:, sample]))
        except DegenerateGeometryError:
            continue
        P = P[np.isfinite(P).all(axis=1)].reshape(-1, 3, 3, 4)
        if not len(P):
            continue
        err = _errors_from_cameras(P, h, pts)
        inl = err < threshold_px
        counts = inl.sum(axis=1)
        for k in range(len(P)):
            c = int(counts[k])
            score = float(np.minimum(err[k], threshold_px).sum())
            if c > best_count or (c == best_count and score < best_err):
                best_count, best_mask, best_err = c, inl[k], score
                best_T = _tensors(P[k].reshape(1, 36))
                lo = _local_optimization(pts, h, best_mask, threshold_px)
                if lo is not None and (lo[0] > best_count or (lo[0] == best_count and lo[2] < best_err)):
                    best_count, best_mask, best_err, best_T = lo[0], lo[1], lo[2], [lo[3]]
                w = best_count / n
                miss = 1.0 - w**6
                if w >= 1.0:
                    needed = it
                elif miss < 1.0:
                    needed = math.ceil(math.log(1.0 - confidence) / math.log(max(1e-300, miss)))
                # else w**6 vanishes next to 1: no bound below max_iterations
    need = 6 if n == 6 else 7
    if best_count < need or not len(best_T):
        raise DegenerateGeometryError(
            f"RANSAC found no tensor with at least {need} inliers (a six-point sample plus "
            f"support) within {threshold_px} px after {it} samples (best: {best_count})."
        )
    T = best_T[0]
    mask = best_mask.copy()
    if refine and best_count > 6:
        # refine, then re-classify every point against the refined tensor: a
        # minimal-sample consensus misses good points that a refined model keeps
        for _ in range(3):
            T = trifocal_refine(T, *pts[:, mask])
            grown = trifocal_point_errors(T, *pts) < threshold_px
            if grown.sum() <= mask.sum() or grown.sum() < 7:
                break
            mask = grown
    return T, mask


def _local_optimization(pts, h, mask, threshold_px, rounds: int = 3):
    """LO-RANSAC step: linear fit on the consensus set, made valid, re-scored."""
    out = None
    for _ in range(rounds):
        if mask.sum() < 8:
            break
        try:
            hn, H = normalize_views(pts[:, mask])
            Tn = _linear_normalized(design_matrix(hn))
            P1, P2, P3, _, _ = _cameras(_pix(Tn, H))
        except DegenerateGeometryError:
            break
        T = normalize_tensor(trifocal_raw(P1, P2, P3))
        err = _errors(T[None], fundamental_raw(P1, P2)[None], h, pts)[0]
        new = err < threshold_px
        c = int(new.sum())
        score = float(np.minimum(err, threshold_px).sum())
        if out is not None and (c, -score) <= (out[0], -out[2]):
            break
        out = (c, new, score, T)
        mask = new
    return out


def trifocal_refine(T, x1, x2, x3, max_iterations: int = 50) -> np.ndarray:
    """Maximum-likelihood refinement (H&Z Alg. 16.3, "gold standard").

    Minimizes the reprojection error of all points in all three views over
    ``P2, P3`` (``P1 = [I | 0]``) and the scene points, with
    ``scipy.optimize.least_squares`` (trust region, sparse Jacobian).

    Parameters
    ----------
    T : (3, 3, 3) array_like
        Initial tensor (pixel coordinates), e.g. from :func:`trifocal_ransac`.
    x1, x2, x3 : (N, 2) array_like
        Inlier correspondences, pixels, N >= 6.
    max_iterations : int
        Bound on the number of Jacobian evaluations.

    Returns
    -------
    (3, 3, 3) ndarray
        Unit-norm, geometrically valid tensor in pixel coordinates.
    """
    from ._checks import as_matrix

    T = as_matrix(T, "T", (3, 3, 3))
    pts = checked_views(x1, x2, x3, 6)
    n = pts.shape[1]
    hn, H = normalize_views(pts)
    Tn = transform_tensor(T, H[0], H[1], H[2])
    _, P2, P3, _, _ = _cameras(Tn / np.linalg.norm(Tn))
    # initial points by DLT in the normalized frame, as (u, v, 1, rho)
    Ps = np.stack([np.hstack([np.eye(3), np.zeros((3, 1))]), P2, P3])
    A = np.concatenate([hn[:, :, :1] * Ps[:, None, 2] - Ps[:, None, 0],
                        hn[:, :, 1:2] * Ps[:, None, 2] - Ps[:, None, 1]], axis=0)
    _, _, Vt = np.linalg.svd(A.transpose(1, 0, 2))
    Xh = Vt[:, -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        X0 = np.stack([Xh[:, 0] / Xh[:, 2], Xh[:, 1] / Xh[:, 2], Xh[:, 3] / Xh[:, 2]], axis=1)
    if not np.isfinite(X0).all():
        X0 = np.column_stack([hn[0, :, :2], np.zeros(n)])
    obs = hn[:, :, :2]
    scale = 1.0 / H[:, 0, 0]  # normalized -> pixel distance

    def residual(p):
        P2 = p[:12].reshape(3, 4)
        P3 = p[12:24].reshape(3, 4)
        uvr = p[24:].reshape(n, 3)
        X = np.column_stack([uvr[:, 0], uvr[:, 1], np.ones(n), uvr[:, 2]])
        r1 = (uvr[:, :2] - obs[0]) * scale[0]
        y2 = X @ P2.T
        y3 = X @ P3.T
        r2 = (y2[:, :2] / y2[:, 2:] - obs[1]) * scale[1]
        r3 = (y3[:, :2] / y3[:, 2:] - obs[2]) * scale[2]
        return np.concatenate([r1.ravel(), r2.ravel(), r3.ravel()])

    S = lil_matrix((6 * n, 24 + 3 * n), dtype=int)
    for i in range(n):
        cols = slice(24 + 3 * i, 27 + 3 * i)
        S[2 * i:2 * i + 2, cols] = 1
        S[2 * n + 2 * i:2 * n + 2 * i + 2, cols] = 1
        S[2 * n + 2 * i:2 * n + 2 * i + 2, 0:12] = 1
        S[4 * n + 2 * i:4 * n + 2 * i + 2, cols] = 1
        S[4 * n + 2 * i:4 * n + 2 * i + 2, 12:24] = 1
    p0 = np.concatenate([P2.ravel(), P3.ravel(), X0.ravel()])
    with np.errstate(divide="ignore", invalid="ignore"):
        r0 = residual(p0)
    if not np.isfinite(r0).all():
        raise DegenerateGeometryError("refinement start is degenerate: a point projects to infinity.")
    sol = least_squares(residual, p0, jac_sparsity=S, method="trf", x_scale="jac",
                        max_nfev=max_iterations, xtol=1e-12, ftol=1e-12)
    p = sol.x
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    Tr = trifocal_raw(P1, p[:12].reshape(3, 4), p[12:24].reshape(3, 4))
    Tp = transform_tensor(Tr, np.linalg.inv(H[0]), np.linalg.inv(H[1]), np.linalg.inv(H[2]))
    return normalize_tensor(Tp)
