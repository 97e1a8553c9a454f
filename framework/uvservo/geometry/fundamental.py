"""Fundamental matrix: normalized eight-point algorithm, robust estimation
through OpenCV (USAC MAGSAC++), epipoles, and F of two cameras.

Convention: ``x2^T F x1 = 0``; ``F x1`` is the epipolar line in view 2.
"""

from __future__ import annotations

import cv2
import numpy as np

from uvservo.errors import DegenerateGeometryError

from ._checks import as_camera, as_matrix, as_point_views, check_no_duplicates, check_not_collinear
from ._linalg import camera_centre_raw, fundamental_raw, homogeneous
from .normalization import normalize_fundamental

__all__ = [
    "fundamental_eight_point",
    "fundamental_robust",
    "fundamental_epipoles",
    "fundamental_from_cameras",
]

_NAMES = ("x1", "x2")
#: Smallest admissible ratio s8/s1 of the eight-point system.
RANK_TOL = 1e-9


def _checked(x1, x2, min_points):
    pts = as_point_views((x1, x2), _NAMES, min_points)
    check_no_duplicates(pts, _NAMES)
    check_not_collinear(pts, _NAMES)
    return pts


def fundamental_eight_point(x1, x2) -> np.ndarray:
    """Normalized eight-point algorithm with rank-2 enforcement (H&Z Alg. 11.1).

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Corresponding pixel coordinates, N >= 8.

    Returns
    -------
    (3, 3) ndarray
        Rank-2, unit-norm ``F`` with ``x2^T F x1 = 0``.
    """
    pts = _checked(x1, x2, 8)
    c = pts.mean(axis=1, keepdims=True)
    s = np.sqrt(2.0) / np.sqrt(((pts - c) ** 2).sum(axis=2)).mean(axis=1)
    h = homogeneous((pts - c) * s[:, None, None])
    A = np.einsum("ni,nj->nij", h[1], h[0]).reshape(-1, 9)
    _, sv, Vt = np.linalg.svd(A, full_matrices=True)
    if not sv[7] > RANK_TOL * sv[0]:
        raise DegenerateGeometryError(
            "the correspondences do not determine F: the eight-point system has a null "
            "space of dimension > 1 (fewer than 8 points in general position, or a "
            "planar scene / pure rotation)."
        )
    U, d, Wt = np.linalg.svd(Vt[-1].reshape(3, 3))
    Fn = (U[:, :2] * d[:2]) @ Wt[:2]
    T = [np.array([[si, 0, -si * ci[0]], [0, si, -si * ci[1]], [0, 0, 1.0]]) for si, ci in zip(s, c[:, 0])]
    return normalize_fundamental(T[1].T @ Fn @ T[0])


def fundamental_robust(
    x1,
    x2,
    threshold_px: float = 1.0,
    confidence: float = 0.999,
    max_iterations: int = 10000,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Robust fundamental matrix with ``cv2.findFundamentalMat``.

    Uses ``cv2.USAC_MAGSAC`` (MAGSAC++) when the OpenCV build has it, else
    ``cv2.FM_RANSAC``.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Corresponding pixel coordinates, N >= 8.
    threshold_px : float
        Maximum distance from an epipolar line, pixels.
    confidence : float
        In (0, 1).
    max_iterations : int
    seed : int
        Seeds OpenCV's random generator (``cv2.setRNGSeed``) for determinism.

    Returns
    -------
    F : (3, 3) ndarray
        Unit norm.
    inliers : (N,) ndarray of bool

    Raises
    ------
    DegenerateGeometryError
        Bad input; no F found; or a planar scene or pure rotation (one
        homography maps all but fewer than two of the inliers).
    """
    pts = _checked(x1, x2, 8)
    if not threshold_px > 0 or not 0 < confidence < 1:
        raise DegenerateGeometryError(
            f"threshold_px must be > 0 and confidence in (0, 1); got {threshold_px}, {confidence}."
        )
    method = getattr(cv2, "USAC_MAGSAC", cv2.FM_RANSAC)
    cv2.setRNGSeed(int(seed))
    F, mask = cv2.findFundamentalMat(pts[0], pts[1], method, float(threshold_px),
                                     float(confidence), int(max_iterations))
    if F is None or F.shape != (3, 3) or mask is None:
        raise DegenerateGeometryError(
            "cv2.findFundamentalMat found no fundamental matrix (too few inliers or "
            "degenerate configuration)."
        )
    inliers = mask.ravel().astype(bool)
    _check_not_planar(pts[:, inliers], float(threshold_px))
    return normalize_fundamental(F), inliers


#: Fewest inliers off the best homography that fix F (plane plus parallax: the
#: homography and two points off it determine the epipole).
MIN_PARALLAX_POINTS = 2


def _check_not_planar(pts: np.ndarray, threshold_px: float) -> None:
    """Raise if one homography maps the inliers ``pts (2, N, 2)`` of view 1 to view 2.

    A planar scene, or a pure rotation of the camera, relates the views by a
    homography ``H``; then every ``F = [e']_x H``, whatever ``e'``, fits every
    point, and the F returned is one of a family. A point counts as off the
    homography when its transfer error exceeds twice the F threshold, so that
    noise alone does not make parallax.
    """
    n = pts.shape[1]
    if n < 4:
        return
    cv2.setRNGSeed(0)
    H, _ = cv2.findHomography(pts[0], pts[1], cv2.RANSAC, 2.0 * threshold_px)
    if H is None or H.shape != (3, 3) or not np.isfinite(H).all():
        return
    x2 = homogeneous(pts[0]) @ H.T
    with np.errstate(divide="ignore", invalid="ignore"):
        err = np.linalg.norm(x2[:, :2] / x2[:, 2:] - pts[1], axis=1)
    off = int(np.sum(~(err <= 2.0 * threshold_px)))
    if off < MIN_PARALLAX_POINTS:
        raise DegenerateGeometryError(
            f"planar scene or pure rotation: one homography maps {n - off} of the {n} inliers of x1 to x2 "
            f"within {2.0 * threshold_px:g} px, so F is not determined; at least {MIN_PARALLAX_POINTS} "
            f"inliers off that homography (scene points off one plane, seen from two centres) were expected."
        )


def fundamental_epipoles(F) -> tuple[np.ndarray, np.ndarray]:
    """Epipoles of a fundamental matrix.

    Parameters
    ----------
    F : (3, 3) array_like
        ``x2^T F x1 = 0``.

    Returns
    -------
    e1, e2 : (3,) ndarray
        Unit homogeneous epipoles, ``F e1 = 0`` (view 1) and ``F^T e2 = 0``
        (view 2); largest-magnitude coordinate positive.
    """
    F = as_matrix(F, "F", (3, 3))
    U, s, Vt = np.linalg.svd(F)
    if s[1] <= 1e-10 * s[0]:
        raise DegenerateGeometryError(f"F must have rank 2; its singular values are {s}.")
    e1, e2 = Vt[2], U[:, 2]
    return e1 * np.sign(e1[np.abs(e1).argmax()]), e2 * np.sign(e2[np.abs(e2).argmax()])


def fundamental_from_cameras(P1, P2) -> np.ndarray:
    """Fundamental matrix of two cameras (H&Z eq. 17.3), ground truth.

    Parameters
    ----------
    P1, P2 : (3, 4) array_like

    Returns
    -------
    (3, 3) ndarray
        Unit norm, ``x2^T F x1 = 0``.

    Raises
    ------
    DegenerateGeometryError
        A camera is not of rank 3, or the centres coincide (``F = 0``).
    """
    P1 = as_camera(P1, "P1")
    P2 = as_camera(P2, "P2")
    C1 = camera_centre_raw(P1)
    if np.linalg.norm(P2 @ C1) <= 1e-10 * np.linalg.norm(P2) * np.linalg.norm(C1):
        raise DegenerateGeometryError(
            "coincident cameras: P1 and P2 have the same centre, so F is undefined."
        )
    return normalize_fundamental(fundamental_raw(P1, P2))
