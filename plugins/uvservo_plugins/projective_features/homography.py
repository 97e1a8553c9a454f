"""Homography from the current to the desired view.

Two ways to the same feature ``s = vec H`` (unit Frobenius norm, ``H ~ I``
at the goal):

- *planar*: when the views are related by homographies (a flat target), ``H``
  is fitted directly to every visible point of the current and desired views
  (normalised DLT; RANSAC over four-point samples where ``robust`` asks for
  it). No 3-D frame is needed, and a flat target cannot give one.
- *frame*: otherwise, ``H`` is the homography induced by the virtual plane
  through three scene points, from cameras in the projective frame fixed at
  teaching, so a non-planar target works too.
"""

from __future__ import annotations

import math
from itertools import combinations
from typing import Literal

import numpy as np
from pydantic import Field

from uvservo.errors import DegenerateGeometryError, LostFeaturesError
from uvservo.geometry import hartley_normalization
from uvservo.geometry.homography import homography_dlt, homography_ransac, planar_residual_px

from ._distinct import check_distinct_points
from ._frame import FrameFeature, FrameFeatureConfig

__all__ = ["HomographyFeature", "HomographyFeatureConfig"]

#: fewest visible points that determine the homography of a planar target
PLANAR_MIN_POINTS = 4


def _triangle_area(x: np.ndarray, tri) -> float:
    a, b, c = x[list(tri)]
    return 0.5 * abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


class HomographyFeatureConfig(FrameFeatureConfig):
    plane_points: tuple[int, int, int] | None = Field(
        None,
        description="frame path: indices of the 3 points spanning the plane; default: the triple with the largest "
        "smallest image area over the initial and desired views",
    )
    planar: Literal["auto", "never", "always"] = Field(
        "auto",
        description="'auto': the homography is fitted directly to the points when every teaching view is related "
        "to the desired one by a homography within planar_tolerance_px (a flat target), and computed in a "
        "projective frame otherwise; 'always': fitted directly (exact only for a flat target); 'never': the "
        "projective frame, which refuses a flat target",
    )
    planar_tolerance_px: float = Field(
        1.0,
        gt=0,
        description="'auto': largest RMS transfer error, px, of the homography from each teaching view (initial, "
        "auxiliary) onto the desired one under which the target counts as planar",
    )


class HomographyFeature(FrameFeature):
    """``s = vec H``, ``H`` the homography from the current to the desired view, unit Frobenius norm.

    On a flat target (see ``planar``) ``H`` is fitted to every visible point of
    the two views, in the desired view's normalised coordinates (or pixels),
    its sign chosen so that the points map in front (the third coordinate of
    ``H x`` positive on average), the counterpart of the frame's cheirality:
    the feature is continuous along the path. Otherwise ``H`` is induced by the
    plane through three scene points (H&Z result 13.6, here from cameras in
    the teaching frame). At the goal ``H = I / sqrt(3)`` either way.
    """

    Config = HomographyFeatureConfig
    planar_advice = (
        "set feature.planar = 'auto' or 'always' (the homography fitted directly to the points), or use "
        "feature 'image-points'"
    )
    planar_undetermined = "the projective frame of the virtual plane through three scene points"

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        #: True when the run fits H directly (a flat target), False in a projective frame
        self.planar = False
        #: largest RMS transfer error, px, of the teaching views onto the desired one (None: not measured)
        self.planar_residual_px: float | None = None

    def start(self, initial, desired, auxiliary=()):
        initial = np.asarray(initial, float)
        desired = np.asarray(desired, float)
        auxiliary = [np.asarray(a, float) for a in auxiliary]
        mode = self.config.planar
        self.planar_residual_px = None
        if mode == "auto":
            self.planar_residual_px = planar_residual_px(desired, [initial, *auxiliary])
        self.planar = mode == "always" or (mode == "auto" and self.planar_residual_px <= self.config.planar_tolerance_px)
        if self.planar:
            return self._start_planar(initial, desired, auxiliary)
        n = initial.shape[0]
        tri = self.config.plane_points
        if tri is None:
            tri = max(combinations(range(n), 3), key=lambda t: min(_triangle_area(initial, t), _triangle_area(desired, t)))
        elif len(set(tri)) != 3 or not all(0 <= i < n for i in tri):
            raise DegenerateGeometryError(f"plane_points must be 3 distinct indices in 0..{n - 1}, got {list(tri)}")
        self.plane = tuple(int(i) for i in tri)
        self._M = None
        return super().start(initial, desired, auxiliary)

    # -- planar target: H fitted to the points --------------------------------------------------

    def _start_planar(self, initial, desired, auxiliary):
        views = {"initial": initial, "desired": desired}
        views.update({f"auxiliary {k}": v for k, v in enumerate(auxiliary)})
        check_distinct_points(type(self).__name__, views, PLANAR_MIN_POINTS)
        self._rng = np.random.default_rng(0)  # RANSAC samples: the same in every run
        self.last_inliers = None
        self.frame = None
        self._P_last, self.hidden_steps = None, 0
        n = desired.shape[0]
        self._n_points = n
        self._ransac = self.config.robust == "ransac" or (self.config.robust == "auto" and n >= 8)
        if self.config.coordinates == "normalized":
            N = hartley_normalization(desired)[1]
        else:
            N = np.eye(3)
        # current and desired points both under the desired view's similarity, fixed for the run
        self._N = N
        self._scale = float(N[0, 0])  # pixels -> feature coordinates (isotropic)
        self._desired_n = desired @ N[:2, :2].T + N[:2, 2]
        self.points = desired  # the shape the views are checked against
        self.selected = np.arange(9)
        self._all_selected = True
        for name, v in views.items():
            if name != "desired":
                self._planar_values(v, robust=False)  # refuses teaching views that do not determine H
        return (np.eye(3) / math.sqrt(3.0)).reshape(9)

    def _planar_values(self, current: np.ndarray, robust: bool) -> np.ndarray:
        current = np.asarray(current, dtype=float)
        if current.shape != (self._n_points, 2):
            raise ValueError(
                f"{type(self).__name__}: expected current points of shape ({self._n_points}, 2), got {current.shape}"
            )
        visible = np.isfinite(current).all(axis=1) & np.isfinite(self._desired_n).all(axis=1)
        if visible.sum() < PLANAR_MIN_POINTS:
            lost = np.flatnonzero(~visible).tolist()
            raise LostFeaturesError(
                f"{type(self).__name__}: points {lost} are missing; {int(visible.sum())} remain but at least "
                f"{PLANAR_MIN_POINTS} are needed"
            )
        c = current[visible] @ self._N[:2, :2].T + self._N[:2, 2]
        d = self._desired_n[visible]
        if robust:
            H, inliers = homography_ransac(
                c, d, self.config.inlier_threshold_px * self._scale, self.config.ransac_iterations, self._rng
            )
            every = np.zeros(self._n_points, dtype=bool)
            every[np.flatnonzero(visible)[inliers]] = True
            self.last_inliers = every
        else:
            H = homography_dlt(c, d, normalize=False)
            self.last_inliers = None if visible.all() else visible
        # sign: the points map in front, sum_k (H x_k)_3 > 0 (x_k with w = 1); at the goal H = +I
        if float(H[2] @ np.append(c.sum(axis=0), len(c))) < 0:
            H = -H
        if self.config.coordinates != "normalized":
            H = np.linalg.solve(self._N, H @ self._N)
            H /= np.linalg.norm(H)
        return H.reshape(9)

    # -- the feature -----------------------------------------------------------------------------

    def compute(self, initial, current, desired):
        if self.planar:
            return self._planar_values(current, robust=self._ransac)
        return super().compute(initial, current, desired)

    def view_features(self, initial, views, desired):
        if not self.planar:
            return super().view_features(initial, views, desired)
        out = []
        for v in views:
            v = np.asarray(v, dtype=float)
            if v.shape != (self._n_points, 2) or not np.isfinite(v).all():
                raise ValueError(
                    f"{type(self).__name__}: a virtual view must be finite points of shape "
                    f"({self._n_points}, 2), got shape {v.shape}"
                )
            # virtual views leave the loop's inliers and RANSAC stream as they were
            kept = self.last_inliers
            out.append(self._planar_values(v, robust=False))
            self.last_inliers = kept
        return out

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
