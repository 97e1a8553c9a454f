"""Input checks shared by the geometry functions (private).

Every check raises :class:`~uvservo.errors.DegenerateGeometryError` with a
message that says what was expected and what came.
"""

from __future__ import annotations

import numpy as np

from uvservo.errors import DegenerateGeometryError
from uvservo.math import checks

__all__: list[str] = []

#: Relative distance under which two image points count as the same point.
DUPLICATE_TOL = 1e-9
#: Ratio of the principal axes of a point cloud under which it counts as a line.
COLLINEAR_TOL = 1e-9


def as_points(x, name: str, min_points: int = 1) -> np.ndarray:
    """Return ``x`` as a finite float ``(N, 2)`` array with ``N >= min_points``."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2:
        raise DegenerateGeometryError(
            f"{name} must be an (N, 2) array of pixel coordinates; got shape {a.shape}."
        )
    if a.shape[0] < min_points:
        raise DegenerateGeometryError(
            f"{name} needs at least {min_points} points; got {a.shape[0]}."
        )
    if not np.isfinite(a).all():
        raise DegenerateGeometryError(f"{name} contains NaN or inf coordinates.")
    return a


def as_point_views(views, names, min_points: int, exact: bool = False) -> np.ndarray:
    """Stack corresponding point sets into a ``(V, N, 2)`` array after checking them."""
    arrays = [as_points(v, n, min_points) for v, n in zip(views, names)]
    counts = [a.shape[0] for a in arrays]
    if len(set(counts)) != 1:
        detail = ", ".join(f"{n}: {c}" for n, c in zip(names, counts))
        raise DegenerateGeometryError(
            f"corresponding point sets must have the same number of points; got {detail}."
        )
    if exact and counts[0] != min_points:
        raise DegenerateGeometryError(
            f"this solver takes exactly {min_points} correspondences; got {counts[0]}."
        )
    return np.stack(arrays)


def check_no_duplicates(pts: np.ndarray, names) -> None:
    """Raise if two points of one view coincide; ``pts`` is ``(V, N, 2)``."""
    n = pts.shape[1]
    if n < 2:
        return
    i, j = np.triu_indices(n, 1)
    d = np.linalg.norm(pts[:, i] - pts[:, j], axis=2)
    scale = np.maximum(np.abs(pts).max(axis=(1, 2)), 1.0)[:, None]
    bad = d <= DUPLICATE_TOL * scale
    if bad.any():
        v, k = np.argwhere(bad)[0]
        raise DegenerateGeometryError(
            f"duplicate points: points {i[k]} and {j[k]} of {names[v]} coincide "
            f"(distance {d[v, k]:.3g} px); distinct points were expected."
        )


def check_not_collinear(pts: np.ndarray, names) -> None:
    """Raise if all points of one view lie on a line; ``pts`` is ``(V, N, 2)``."""
    c = pts - pts.mean(axis=1, keepdims=True)
    cov = np.einsum("vni,vnj->vij", c, c)
    ev = np.linalg.eigvalsh(cov)
    ratio = ev[:, 0] / np.maximum(ev[:, 1], np.finfo(float).tiny)
    bad = np.flatnonzero(ratio < COLLINEAR_TOL**2)
    if bad.size:
        raise DegenerateGeometryError(
            f"collinear points: all points of {names[bad[0]]} lie on one line; "
            "points in general position were expected."
        )


def as_matrix(m, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """Return ``m`` as a finite, not all-zero float array of the given shape.

    :func:`uvservo.math.checks.as_matrix` raising ``DegenerateGeometryError``.
    """
    return checks.as_matrix(m, shape, name, nonzero=True, error=DegenerateGeometryError)


def as_camera(P, name: str) -> np.ndarray:
    """Return ``P`` as a finite ``(3, 4)`` camera matrix of rank 3."""
    a = as_matrix(P, name, (3, 4))
    s = np.linalg.svd(a, compute_uv=False)
    if s[2] <= 1e-12 * s[0]:
        raise DegenerateGeometryError(
            f"{name} must have rank 3; its singular values are {s}."
        )
    return a
