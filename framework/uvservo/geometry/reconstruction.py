"""Projective reconstruction helpers: camera centres, triangulation, resection.

These are what makes the six-point setting well-posed near convergence: the
scene is reconstructed once from a well-conditioned triple of views, and the
current camera is then resected from the six current image points (see
docs/geometry.md, "T(i, d, d) and convergence").
"""

from __future__ import annotations

import numpy as np

from uvservo.errors import DegenerateGeometryError

from ._checks import as_camera, as_point_views, as_points, check_no_duplicates
from ._linalg import camera_centre_raw
from .normalization import hartley_normalization

__all__ = ["camera_centre", "triangulate_points", "resect_camera"]  # and the private helpers below


def camera_centre(P) -> np.ndarray:
    """Homogeneous centre of a camera (its null vector).

    The checked form of :func:`~uvservo.geometry.camera_centre_raw`.

    Parameters
    ----------
    P : (3, 4) array_like
        Finite, rank 3 (else ``DegenerateGeometryError``).

    Returns
    -------
    (4,) ndarray
        Unit norm, ``P @ C = 0``; the sign of ``camera_centre_raw(P)``.
    """
    C = camera_centre_raw(as_camera(P, "P"))
    return C / np.linalg.norm(C)


def triangulate_points(cameras, points) -> np.ndarray:
    """Linear (DLT) triangulation from two or more views.

    Parameters
    ----------
    cameras : sequence of (3, 4) array_like
        ``V >= 2`` cameras in one projective frame.
    points : sequence of (N, 2) array_like
        Corresponding pixel coordinates, one array per camera.

    Returns
    -------
    (N, 4) ndarray
        Homogeneous scene points, unit norm.
    """
    Ps = [as_camera(P, f"cameras[{v}]") for v, P in enumerate(cameras)]
    if len(Ps) < 2 or len(Ps) != len(points):
        raise DegenerateGeometryError(
            f"triangulation needs >= 2 cameras and one point set per camera; got "
            f"{len(Ps)} cameras and {len(points)} point sets."
        )
    pts = as_point_views(points, [f"points[{v}]" for v in range(len(Ps))], 1)
    return _triangulate(Ps, pts)


def triangulate_resected(cameras: list[np.ndarray], views: np.ndarray) -> np.ndarray:
    """:func:`triangulate_points` for cameras that resection gave (private helper).

    ``cameras`` are unit-norm ``(3, 4)`` arrays and ``views (V, N, 2)`` were
    checked: the cameras' rank is checked in one batched SVD, and any camera
    that fails it goes through :func:`triangulate_points`, which names it.
    """
    stack = np.stack(cameras)
    s = np.linalg.svd(stack, compute_uv=False)
    if not (np.isfinite(s).all() and (s[:, 0] > 0).all() and (s[:, 2] > 1e-12 * s[:, 0]).all()):
        return triangulate_points(cameras, list(views))
    return _triangulate(cameras, views)


def _triangulate(Ps, pts) -> np.ndarray:
    """:func:`triangulate_points` of checked cameras ``Ps`` and point views ``pts (V, N, 2)``."""
    rows = []
    for P, x in zip(Ps, pts):
        Pn = P / np.linalg.norm(P)
        rows.append(x[:, :1] * Pn[2] - Pn[0])
        rows.append(x[:, 1:] * Pn[2] - Pn[1])
    A = np.stack(rows, axis=1)  # (N, 2V, 4)
    _, s, Vt = np.linalg.svd(A)
    if np.any(s[:, 2] <= 1e-12 * s[:, 0]):
        raise DegenerateGeometryError(
            "triangulation is undetermined for some point: its rays coincide "
            "(coincident camera centres or point on the baseline)."
        )
    return Vt[:, -1]


def resect_camera(X, x) -> np.ndarray:
    """Camera from scene-image correspondences (normalized DLT, H&Z Alg. 7.1).

    Parameters
    ----------
    X : (N, 3) or (N, 4) array_like
        Scene points, Euclidean or homogeneous, any projective frame; N >= 6.
    x : (N, 2) array_like
        Their images, pixels.

    Returns
    -------
    (3, 4) ndarray
        Unit Frobenius norm, sign such that points have positive depth on
        average.
    """
    Xh = np.asarray(X, dtype=float)
    if Xh.ndim != 2 or Xh.shape[1] not in (3, 4):
        raise DegenerateGeometryError(f"X must be an (N, 3) or (N, 4) array; got shape {Xh.shape}.")
    if not np.isfinite(Xh).all():
        raise DegenerateGeometryError("X contains NaN or inf coordinates.")
    if Xh.shape[1] == 3:
        Xh = np.hstack([Xh, np.ones((len(Xh), 1))])
    x = as_points(x, "x", 6)
    if len(Xh) != len(x):
        raise DegenerateGeometryError(
            f"X and x must have the same number of points; got {len(Xh)} and {len(x)}."
        )
    return ResectionViews([x]).resect(Xh)[0]


class ResectionViews:
    """Views prepared once for resecting their cameras from many point sets (private helper).

    The teaching frame resects the same few views from a dozen candidate
    reconstructions and along its refinement: the views' checks and Hartley
    normalizations are done once, and every view is resected in one batched
    SVD. Each camera is the one :func:`resect_camera` gives, to the last bit.

    Parameters
    ----------
    views : sequence of (N, 2) float arrays, pixels
        Checked by the caller (finite, N >= 6); duplicate points are found
        here and reported when the view is resected.
    """

    def __init__(self, views):
        self.views = [np.asarray(v, dtype=float) for v in views]
        self._duplicates: list[DegenerateGeometryError | None] = []
        norms = []
        for v in self.views:
            try:
                check_no_duplicates(v[None], ["x"])
                self._duplicates.append(None)
            except DegenerateGeometryError as err:
                self._duplicates.append(err)
            norms.append(hartley_normalization(v))
        self._xn = np.stack([xn for xn, _ in norms])  # (V, N, 2)
        self._H = [H for _, H in norms]

    def resect(self, Xh: np.ndarray) -> list[np.ndarray]:
        """The cameras ``(3, 4)`` of every view from homogeneous scene points ``Xh (N, 4)``.

        Raises DegenerateGeometryError for the first view, in order, whose
        points coincide or do not determine its camera.
        """
        Xn = Xh / np.linalg.norm(Xh, axis=1, keepdims=True)
        xn = self._xn
        V, n = xn.shape[0], xn.shape[1]
        A = np.zeros((V, 2 * n, 12))
        A[:, 0::2, 4:8] = -Xn
        A[:, 0::2, 8:12] = xn[:, :, 1:2] * Xn
        A[:, 1::2, 0:4] = Xn
        A[:, 1::2, 8:12] = -xn[:, :, 0:1] * Xn
        _, s, Vt = np.linalg.svd(A)
        cams = []
        for k in range(V):
            if self._duplicates[k] is not None:
                raise self._duplicates[k]
            if s[k, 10] <= 1e-10 * s[k, 0]:
                raise DegenerateGeometryError(
                    "resection is undetermined: the scene points are (nearly) coplanar or "
                    f"otherwise degenerate (s11/s1 = {s[k, 10] / s[k, 0]:.2e})."
                )
            P = np.linalg.solve(self._H[k], Vt[k, -1].reshape(3, 4))
            depth = (Xh @ P[2]) * Xh[:, 3]
            if depth.sum() < 0:
                P = -P
            cams.append(P / np.linalg.norm(P))
        return cams
