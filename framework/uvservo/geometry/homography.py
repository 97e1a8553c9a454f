"""Homographies between two views: robust estimation (OpenCV), the
homography of a scene plane given the cameras, and the homography induced by
the plane through three points given F (H&Z Result 13.6), so homography
features exist for a non-planar target.

Convention: ``x2 ~ H x1``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from uvservo.errors import DegenerateGeometryError

from ._checks import as_camera, as_matrix, as_point_views, check_no_duplicates, check_not_collinear
from ._linalg import camera_centre_raw, homogeneous, skew
from .normalization import hartley_normalization, normalize_homography

__all__ = [
    "homography_robust",
    "homography_from_cameras",
    "homography_from_fundamental",
    "homography_dlt",
    "homography_transfer_errors",
    "homography_ransac",
    "planar_residual_px",
]

_METHODS = {"magsac": "USAC_MAGSAC", "ransac": "RANSAC", "lmeds": "LMEDS", "all": None}


def homography_robust(
    x1,
    x2,
    threshold_px: float = 3.0,
    method: str = "magsac",
    confidence: float = 0.999,
    max_iterations: int = 2000,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Homography from point correspondences with ``cv2.findHomography``.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Corresponding pixel coordinates, N >= 4.
    threshold_px : float
        Reprojection threshold, pixels (robust methods).
    method : {"magsac", "ransac", "lmeds", "all"}
        ``"all"`` is the plain least-squares fit on every point. ``"magsac"``
        falls back to ``"ransac"`` if the OpenCV build lacks USAC.
    confidence : float
    max_iterations : int
    seed : int
        Seeds OpenCV's random generator.

    Returns
    -------
    H : (3, 3) ndarray
        Unit norm, ``x2 ~ H x1``.
    inliers : (N,) ndarray of bool

    Raises
    ------
    DegenerateGeometryError
        Bad input; collinear points (in either view, or among the inliers);
        or no homography found.
    """
    if method not in _METHODS:
        raise DegenerateGeometryError(
            f"Unknown homography method {method!r}. Available: {', '.join(_METHODS)}."
        )
    pts = as_point_views((x1, x2), ("x1", "x2"), 4)
    check_no_duplicates(pts, ("x1", "x2"))
    check_not_collinear(pts, ("x1", "x2"))
    flag = 0 if _METHODS[method] is None else getattr(cv2, _METHODS[method], cv2.RANSAC)
    cv2.setRNGSeed(int(seed))
    H, mask = cv2.findHomography(pts[0], pts[1], flag, float(threshold_px),
                                 maxIters=int(max_iterations), confidence=float(confidence))
    if H is None or H.shape != (3, 3) or not np.isfinite(H).all() or abs(np.linalg.det(H)) < 1e-300:
        raise DegenerateGeometryError(
            "cv2.findHomography found no homography (collinear points or too few inliers)."
        )
    inliers = mask.ravel().astype(bool)
    if inliers.sum() < 4:
        raise DegenerateGeometryError(
            f"cv2.findHomography kept {int(inliers.sum())} inliers; at least 4 determine a homography."
        )
    try:
        check_not_collinear(pts[:, inliers], ("the inliers of x1", "the inliers of x2"))
    except DegenerateGeometryError as err:
        raise DegenerateGeometryError(f"{err} The homography of a line of points is not determined.") from None
    return normalize_homography(H), inliers


def homography_from_cameras(P1, P2, plane) -> np.ndarray:
    """Homography induced by a scene plane between two views.

    ``H = P2 ((pi . C1) I - C1 pi^T) P1^+``: back-project ``x1``, intersect
    with the plane, project into view 2.

    Parameters
    ----------
    P1, P2 : (3, 4) array_like
    plane : (4,) array_like
        Homogeneous plane ``pi`` (``pi . X = 0``) in the cameras' frame.

    Returns
    -------
    (3, 3) ndarray
        Unit norm, ``x2 ~ H x1`` for images of points on the plane.
    """
    P1 = as_camera(P1, "P1")
    P2 = as_camera(P2, "P2")
    pi = as_matrix(plane, "plane", (4,))
    C1 = camera_centre_raw(P1)
    C1 = C1 / np.linalg.norm(C1)
    k = float(pi @ C1)
    if abs(k) <= 1e-10 * np.linalg.norm(pi):
        raise DegenerateGeometryError(
            "the plane passes through the centre of P1: it induces no homography."
        )
    H = P2 @ (k * np.eye(4) - np.outer(C1, pi)) @ np.linalg.pinv(P1)
    if abs(np.linalg.det(H)) <= 1e-12 * np.linalg.norm(H) ** 3:
        raise DegenerateGeometryError(
            "the plane passes through the centre of P2: the induced homography is singular."
        )
    return normalize_homography(H)


def homography_from_fundamental(F, x1, x2) -> np.ndarray:
    """Homography of the plane through three scene points, given F (H&Z Result 13.6).

    ``H = A - e' (M^{-1} b)^T`` with ``A = [e']_x F``, ``M`` the rows ``x_i^T``
    and ``b_i = (x2_i x (A x1_i))^T (x2_i x e') / |x2_i x e'|^2``.

    Parameters
    ----------
    F : (3, 3) array_like
        ``x2^T F x1 = 0``.
    x1, x2 : (3, 2) array_like
        Three correspondences (pixels) consistent with ``F``; not collinear in
        view 1 and not at the epipole in view 2.

    Returns
    -------
    (3, 3) ndarray
        Unit norm, ``x2 ~ H x1`` for the three points, compatible with ``F``
        (``H^T F`` is skew-symmetric).
    """
    F = as_matrix(F, "F", (3, 3))
    pts = as_point_views((x1, x2), ("x1", "x2"), 3, exact=True)
    check_no_duplicates(pts, ("x1", "x2"))
    U, s, _ = np.linalg.svd(F)
    if s[1] <= 1e-10 * s[0]:
        raise DegenerateGeometryError(f"F must have rank 2; its singular values are {s}.")
    e2 = U[:, 2]
    h1, h2 = homogeneous(pts[0]), homogeneous(pts[1])
    A = skew(e2) @ F
    M = h1
    if abs(np.linalg.det(M)) <= 1e-10 * np.prod(np.linalg.norm(M, axis=1)):
        raise DegenerateGeometryError("collinear points: the three points of x1 lie on a line.")
    c = np.cross(h2, e2)
    cc = (c * c).sum(axis=1)
    if np.any(cc <= 1e-20 * (h2 * h2).sum(axis=1)):
        raise DegenerateGeometryError("a point of x2 coincides with the epipole; it fixes no plane.")
    b = (np.cross(h2, h1 @ A.T) * c).sum(axis=1) / cc
    H = A - np.outer(e2, np.linalg.solve(M, b))
    return normalize_homography(H)


def _dlt_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The DLT system ``(2N, 9)`` of ``b ~ H a`` for points ``a, b (N, 2)`` (inhomogeneous, w = 1)."""
    n = len(a)
    A = np.zeros((2 * n, 9))
    u, v = a[:, 0], a[:, 1]
    x, y = b[:, 0], b[:, 1]
    A[0::2, 3], A[0::2, 4], A[0::2, 5] = -u, -v, -1.0
    A[0::2, 6], A[0::2, 7], A[0::2, 8] = y * u, y * v, y
    A[1::2, 0], A[1::2, 1], A[1::2, 2] = u, v, 1.0
    A[1::2, 6], A[1::2, 7], A[1::2, 8] = -x * u, -x * v, -x
    return A


def homography_dlt(x1, x2, normalize: bool = True) -> np.ndarray:
    """Homography ``x2 ~ H x1`` from N >= 4 correspondences by the (normalised) DLT.

    Least squares of the algebraic error over every correspondence (H&Z
    Alg. 4.2): each view is first moved by its Hartley normalization
    (``normalize=True``), or taken as it is (``normalize=False``, for points
    already in well-scaled coordinates).

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Corresponding points, pixels, finite, N >= 4.
    normalize : bool

    Returns
    -------
    (3, 3) ndarray
        ``H`` with unit Frobenius norm; its sign is not fixed.

    Raises
    ------
    DegenerateGeometryError
        Fewer than 4 points, non-finite points, or a configuration (three of
        four collinear, all on a line) that leaves ``H`` undetermined.
    """
    a = np.asarray(x1, dtype=float)
    b = np.asarray(x2, dtype=float)
    if a.ndim != 2 or a.shape[1:] != (2,) or b.shape != a.shape or len(a) < 4:
        raise DegenerateGeometryError(
            f"a homography needs two (N, 2) arrays of the same N >= 4 points; got shapes {a.shape} and {b.shape}"
        )
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise DegenerateGeometryError("a homography is fitted to finite points only; got NaN or inf")
    if normalize:
        _, T1 = hartley_normalization(a)
        _, T2 = hartley_normalization(b)
        a = a @ T1[:2, :2].T + T1[:2, 2]
        b = b @ T2[:2, :2].T + T2[:2, 2]
    _, s, Vt = np.linalg.svd(_dlt_rows(a, b), full_matrices=len(a) < 5)
    # the null space must be one-dimensional: the second smallest singular value away from zero
    if not s[min(7, len(s) - 1)] > 1e-10 * s[0]:
        raise DegenerateGeometryError(
            "the points do not determine a homography (three of four collinear, or all on one line)"
        )
    H = Vt[-1].reshape(3, 3)
    if normalize:
        H = np.linalg.solve(T2, H @ T1)
    return H / np.linalg.norm(H)


def homography_transfer_errors(H, x1, x2) -> np.ndarray:
    """Distances ``(N,)`` px between ``x2 (N, 2)`` and ``H`` applied to ``x1 (N, 2)``; inf where undefined."""
    h = np.column_stack([np.asarray(x1, float), np.ones(len(x1))]) @ np.asarray(H, float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.linalg.norm(h[:, :2] / h[:, 2:3] - np.asarray(x2, float), axis=1)
    return np.where(np.isfinite(d), d, np.inf)


def homography_ransac(
    x1, x2, threshold_px: float, iterations: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Homography ``x2 ~ H x1`` from the largest set of correspondences consistent within ``threshold_px``.

    The fit on every point is kept when every point agrees with it (no draw
    is made then); otherwise four-point samples are drawn from ``rng`` (at
    most ``iterations``, fewer once 99 % confidence is reached), and the
    consensus is refitted by the normalised DLT.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Finite corresponding points, pixels, N >= 4.
    threshold_px : float
        Largest transfer error in view 2 of an inlier, pixels.
    iterations : int
        Most samples drawn.
    rng : numpy.random.Generator
        Seeded by the caller: the samples are reproducible.

    Returns
    -------
    H : (3, 3) ndarray
        Unit Frobenius norm, sign not fixed.
    inliers : (N,) ndarray of bool

    Raises
    ------
    DegenerateGeometryError
        Fewer than 4 points agree on a homography.
    """
    a = np.asarray(x1, dtype=float)
    b = np.asarray(x2, dtype=float)
    H = homography_dlt(a, b)
    best = homography_transfer_errors(H, a, b) <= threshold_px
    if best.all():
        return H, best
    n, needed, k = len(a), iterations, 0
    while k < min(needed, iterations):
        k += 1
        sample = rng.choice(n, 4, replace=False)
        try:
            candidate = homography_transfer_errors(homography_dlt(a[sample], b[sample]), a, b) <= threshold_px
        except DegenerateGeometryError:
            continue
        if candidate.sum() > best.sum():
            best = candidate
            share = best.sum() / n
            needed = int(np.ceil(np.log(0.01) / np.log(max(1e-12, 1.0 - share**4)))) if share < 1 else 0
    if best.sum() < 4:
        raise DegenerateGeometryError(
            f"no 4 of the {n} points agree on a homography within {threshold_px} px (best {int(best.sum())})"
        )
    for _ in range(2):  # refit on the consensus, then re-classify every point against the refit
        H = homography_dlt(a[best], b[best])
        refit = homography_transfer_errors(H, a, b) <= threshold_px
        if refit.sum() < 4 or np.array_equal(refit, best):
            break
        best = refit
    return H, best


def planar_residual_px(reference, views) -> float:
    """How far a set of views is from being related by homographies, pixels.

    For every view in ``views``, the homography onto ``reference`` is fitted
    to the points seen in both (normalised DLT) and its RMS transfer error
    taken; the largest over the views is returned. The views of a planar
    scene, or of any scene from one centre, give zero (image noise aside).

    Parameters
    ----------
    reference : (N, 2) array_like
        Pixels; NaN rows are missing points.
    views : sequence of (N, 2) array_like

    Returns
    -------
    float
        Pixels; ``inf`` when a view shares fewer than 5 points with the
        reference or does not determine a homography (a homography fits any
        4 points, so they say nothing of planarity).
    """
    ref = np.asarray(reference, dtype=float)
    worst = 0.0
    for v in views:
        v = np.asarray(v, dtype=float)
        both = np.isfinite(ref).all(axis=1) & np.isfinite(v).all(axis=1)
        if both.sum() < 5:
            return math.inf
        try:
            H = homography_dlt(v[both], ref[both])
        except DegenerateGeometryError:
            return math.inf
        worst = max(worst, float(np.sqrt(np.mean(homography_transfer_errors(H, v[both], ref[both]) ** 2))))
    return worst
