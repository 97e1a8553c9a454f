"""Distinct points of the teaching views (private).

Not a component: the built-in features check at :meth:`start` that the
teaching views hold enough distinct points to determine them, so a degenerate
target ends the run with ``degenerate_geometry`` rather than a false success.
"""

from __future__ import annotations

import numpy as np

from uvservo.errors import DegenerateGeometryError

__all__ = ["check_distinct_points"]

#: Distance, relative to the largest coordinate (at least 1 px), under which two image points coincide.
COINCIDENT_TOL = 1e-9


def _distinct(points: np.ndarray) -> tuple[int, list[list[int]]]:
    """Number of distinct finite points of ``points (N, 2)`` and the groups of coincident ones."""
    finite = np.flatnonzero(np.isfinite(points).all(axis=1))
    x = points[finite]
    tol = COINCIDENT_TOL * max(float(np.abs(x).max(initial=0.0)), 1.0)
    groups: list[list[int]] = []
    for i, p in zip(finite, x):
        for g in groups:
            if np.linalg.norm(points[g[0]] - p) <= tol:
                g.append(int(i))
                break
        else:
            groups.append([int(i)])
    return len(groups), [g for g in groups if len(g) > 1]


def check_distinct_points(who: str, views: dict[str, np.ndarray], minimum: int) -> None:
    """Raise unless every teaching view in ``views`` (name -> ``(N, 2)`` pixels) has ``minimum`` distinct points.

    Raises
    ------
    DegenerateGeometryError
        Names ``who``, the view, how many distinct points it has and which coincide.
    """
    for name, pts in views.items():
        pts = np.asarray(pts, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise DegenerateGeometryError(f"{who}: the {name} view must be an (N, 2) array of pixels, got shape {pts.shape}")
        count, groups = _distinct(pts)
        if count < minimum:
            same = "; ".join(f"points {g} coincide" for g in groups) or "points are missing"
            raise DegenerateGeometryError(
                f"{who}: degenerate target: the {name} view has {count} distinct point(s) of {pts.shape[0]} "
                f"({same}); at least {minimum} distinct points are needed"
            )
