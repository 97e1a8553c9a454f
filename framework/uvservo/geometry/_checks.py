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
#: Largest admissible magnitude of a pixel coordinate: float64 resolves no
#: sub-pixel detail beyond it, and the products the solvers form would overflow.
MAX_COORDINATE_PX = 1e15


def as_numeric(x, name: str, what: str) -> np.ndarray:
    """``x`` as a float ndarray; raise naming ``name`` unless it holds real numbers.

    ``np.asarray(x, dtype=float)`` alone parses strings such as ``"1.5"`` and
    raises a bare ``ValueError`` on others: neither names the argument.
    """
    try:
        raw = np.asarray(x)
    except (ValueError, TypeError) as err:  # ragged nesting
        raise DegenerateGeometryError(f"{name} must be {what}; got an object numpy cannot read as an array ({err}).") from None
    if raw.dtype.kind not in "biuf":
        try:
            if raw.dtype.kind != "O":
                raise TypeError
            return raw.astype(float, copy=False)
        except (ValueError, TypeError):
            raise DegenerateGeometryError(
                f"{name} must be {what}; got an array of dtype {raw.dtype} (numbers were expected)."
            ) from None
    return raw.astype(float, copy=False)


def as_points(x, name: str, min_points: int = 1) -> np.ndarray:
    """Return ``x`` as a finite float ``(N, 2)`` array with ``N >= min_points``."""
    a = as_numeric(x, name, "an (N, 2) array of pixel coordinates")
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
    big = np.abs(a).max(initial=0.0)
    if big > MAX_COORDINATE_PX:
        raise DegenerateGeometryError(
            f"{name} has a coordinate of magnitude {big:.3g}; pixel coordinates of magnitude at most "
            f"{MAX_COORDINATE_PX:.0e} were expected."
        )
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
    a = as_numeric(m, name, f"an array of shape {shape}")
    return checks.as_matrix(a, shape, name, nonzero=True, error=DegenerateGeometryError)


def as_camera(P, name: str) -> np.ndarray:
    """Return ``P`` as a finite ``(3, 4)`` camera matrix of rank 3."""
    a = as_matrix(P, name, (3, 4))
    s = np.linalg.svd(a, compute_uv=False)
    if s[2] <= 1e-12 * s[0]:
        raise DegenerateGeometryError(
            f"{name} must have rank 3; its singular values are {s}."
        )
    return a
