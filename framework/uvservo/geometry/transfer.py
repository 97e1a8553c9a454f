"""Point transfer with the trifocal tensor (H&Z Sec. 15.1.4 / Alg. 16.x).

A correspondence ``x1 <-> x2`` is transferred to view 3 through the line of
view 2 that passes through ``x2`` perpendicular to the epipolar line
``F21 x1``; the transfer is then ``x3^k = x1^i l'_j T_i^{jk}``.
"""

from __future__ import annotations

import numpy as np

from uvservo.errors import DegenerateGeometryError

from ._checks import as_matrix, as_point_views
from ._linalg import homogeneous, skew
from .trifocal import _cameras

__all__ = ["transfer_points", "transfer_error"]


def _transfer_h(T: np.ndarray, F21: np.ndarray, h1: np.ndarray, h2: np.ndarray) -> np.ndarray:
    """Homogeneous transfer ``(..., N, 3)``; ``T (..., 3, 3, 3)``, ``F21 (..., 3, 3)``."""
    le = np.einsum("...ij,...nj->...ni", F21, h1)
    l1, l2 = le[..., 0], le[..., 1]
    lp = np.stack([l2, -l1, -h2[..., 0] * l2 + h2[..., 1] * l1], axis=-1)
    return np.einsum("...ni,...nj,...ijk->...nk", h1, lp, T)


def _dehomogenize(h: np.ndarray) -> np.ndarray:
    w = h[..., 2:3]
    scale = np.abs(h).max(axis=-1, keepdims=True)
    ok = np.abs(w) > 1e-12 * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(ok, h[..., :2] / np.where(ok, w, 1.0), np.inf)
    return x


def _f21(T: np.ndarray) -> np.ndarray:
    _, P2, _, e2, _ = _cameras(T)
    return skew(e2) @ P2[:, :3]


def transfer_points(T, x1, x2) -> np.ndarray:
    """Transfer correspondences of views 1 and 2 to view 3.

    Parameters
    ----------
    T : (3, 3, 3) array_like
        Trifocal tensor (pixel coordinates).
    x1, x2 : (N, 2) array_like
        Corresponding points in views 1 and 2, pixels. ``x2`` need not lie
        exactly on the epipolar line of ``x1``.

    Returns
    -------
    (N, 2) ndarray
        Transferred points in view 3, pixels.

    Raises
    ------
    DegenerateGeometryError
        Bad input, or a point cannot be transferred (``x1`` at the epipole, or
        its transfer at infinity).
    """
    T = as_matrix(T, "T", (3, 3, 3))
    pts = as_point_views((x1, x2), ("x1", "x2"), 1)
    h = homogeneous(pts)
    x3 = _dehomogenize(_transfer_h(T, _f21(T), h[0], h[1]))
    bad = ~np.isfinite(x3).all(axis=1)
    if bad.any():
        raise DegenerateGeometryError(
            f"points {np.flatnonzero(bad).tolist()} cannot be transferred: x1 is at the "
            "epipole or the transferred point is at infinity."
        )
    return x3


def transfer_error(T, x1, x2, x3) -> np.ndarray:
    """Distance in view 3 between observed and transferred points.

    Parameters
    ----------
    T : (3, 3, 3) array_like
    x1, x2, x3 : (N, 2) array_like
        Corresponding pixel coordinates.

    Returns
    -------
    (N,) ndarray
        Pixels; ``inf`` for points that cannot be transferred.
    """
    T = as_matrix(T, "T", (3, 3, 3))
    pts = as_point_views((x1, x2, x3), ("x1", "x2", "x3"), 1)
    h = homogeneous(pts)
    y = _dehomogenize(_transfer_h(T, _f21(T), h[0], h[1]))
    with np.errstate(invalid="ignore"):
        d = np.linalg.norm(y - pts[2], axis=1)
    return np.where(np.isfinite(d), d, np.inf)
