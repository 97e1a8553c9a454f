"""Homographies between two views: robust estimation (OpenCV), the
homography of a scene plane given the cameras, and the homography induced by
the plane through three points given F (H&Z Result 13.6), so homography
features exist for a non-planar target.

Convention: ``x2 ~ H x1``.
"""

from __future__ import annotations

import cv2
import numpy as np

from uvservo.errors import DegenerateGeometryError

from ._checks import as_camera, as_matrix, as_point_views, check_no_duplicates, check_not_collinear
from ._linalg import camera_centre_raw, homogeneous, skew
from .normalization import normalize_homography

__all__ = ["homography_robust", "homography_from_cameras", "homography_from_fundamental"]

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
