"""Plane-induced homography from the current to the desired view."""

from __future__ import annotations

from itertools import combinations

import numpy as np
from pydantic import Field

from uvservo.errors import DegenerateGeometryError

from ._frame import FrameFeature, FrameFeatureConfig

__all__ = ["HomographyFeature", "HomographyFeatureConfig"]


def _triangle_area(x: np.ndarray, tri) -> float:
    a, b, c = x[list(tri)]
    return 0.5 * abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


class HomographyFeatureConfig(FrameFeatureConfig):
    plane_points: tuple[int, int, int] | None = Field(
        None,
        description="indices of the 3 points spanning the plane; default: the triple with the largest "
        "smallest image area over the initial and desired views",
    )


class HomographyFeature(FrameFeature):
    """``s = vec H``, ``H`` the homography from the current to the desired view
    induced by the plane through three scene points, unit Frobenius norm.

    The plane is a virtual one through three of the points, so the feature
    works with a non-planar target (H&Z result 13.6, here from cameras in
    the teaching frame). At the goal ``H = I / sqrt(3)``.
    """

    Config = HomographyFeatureConfig

    def start(self, initial, desired, auxiliary=()):
        initial = np.asarray(initial, float)
        desired = np.asarray(desired, float)
        n = initial.shape[0]
        tri = self.config.plane_points
        if tri is None:
            tri = max(combinations(range(n), 3), key=lambda t: min(_triangle_area(initial, t), _triangle_area(desired, t)))
        elif len(set(tri)) != 3 or not all(0 <= i < n for i in tri):
            raise DegenerateGeometryError(f"plane_points must be 3 distinct indices in 0..{n - 1}, got {list(tri)}")
        self.plane = tuple(int(i) for i in tri)
        self._M = None
        return super().start(initial, desired, auxiliary)

    def values(self, P_current):
        if self._M is None:
            # the plane's three points span it: plane coordinates -> scene points (4, 3)
            self._M = self.points[list(self.plane)].T
            self._H_d = self.P_desired @ self._M
        H_c = P_current @ self._M
        try:
            H = self._H_d @ np.linalg.inv(H_c)
        except np.linalg.LinAlgError:
            raise DegenerateGeometryError("the current camera centre lies on the homography's plane") from None
        H = H.reshape(9)
        return H / np.sqrt(H @ H)
