"""Shared machinery of the features computed in a fixed projective frame.

Not a component: the ``trifocal``, ``epipolar`` and ``homography`` features
build on it. At :meth:`start` a projective frame is fixed from the initial,
desired and auxiliary teaching views (six-point solver, then alternating
resection and triangulation); every later view's camera is resected from the
scene points. Camera signs follow cheirality (the scene lies in front of
every real camera), so every quantity built from cameras has a definite,
path-independent sign: no reference tensor is needed to keep it continuous.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from typing import Literal

import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.errors import DegenerateGeometryError, LostFeaturesError
from uvservo.geometry.frame import ProjectiveFrame, projective_frame
from uvservo.geometry.homography import planar_residual_px
from uvservo.geometry.normalization import hartley_normalization
from uvservo.interfaces import ProjectiveFeature

from ._distinct import check_distinct_points

__all__ = ["FrameFeatureConfig", "FrameFeature", "PLANAR_TOLERANCE_PX"]

#: RMS transfer error, px, of the homographies from every teaching view onto the desired one, under which the
#: scene counts as planar (a flat target): its points then fix no projective frame
PLANAR_TOLERANCE_PX = 1.0


def _project(P: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Image ``(2,)`` px of the homogeneous scene point ``X (4,)`` under camera ``P (3, 4)``."""
    h = P @ X
    return h[:2] / h[2]


class FrameFeatureConfig(ComponentConfig):
    robust: Literal["auto", "ransac", "off"] = Field(
        "auto",
        description="resection of the current camera: 'ransac' over six-point samples, rejecting wrong "
        "correspondences in every frame; 'off': least squares over every visible point; 'auto': 'ransac' from "
        "8 points on",
    )
    inlier_threshold_px: float = Field(
        3.0, gt=0, description="RANSAC: a point reprojected farther than this from where it is seen is an outlier"
    )
    ransac_iterations: int = Field(200, ge=1, description="RANSAC: most six-point samples drawn per frame")
    refine_iterations: int = Field(
        10, ge=0, description="alternations of resection and triangulation when fixing the frame"
    )
    max_hidden_steps: int = Field(
        10,
        ge=0,
        description="steps running on which one point may be missing with exactly one too few left (a marker "
        "hidden behind another, say): the camera is then the one of the visible points that images the hidden "
        "point nearest where the last camera computed imaged it; 0: a point too few ends the run",
    )
    coordinates: Literal["normalized", "pixel"] = Field(
        "normalized",
        description=(
            "'normalized': image coordinates under a similarity fixed once per run from the teaching "
            "views (centroid to the origin, mean distance sqrt(2); the initial view's for the initial "
            "camera, the desired view's for the current and desired cameras), which balances the "
            "feature's sensitivity to every motion; 'pixel': raw pixel coordinates"
        ),
    )


class FrameFeature(ProjectiveFeature):
    """Base of features that are functions of the current camera in a fixed frame."""

    Config = FrameFeatureConfig
    #: fewest visible points that determine the current camera
    min_points = 6

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.last_inliers: np.ndarray | None = None
        self._rng = np.random.default_rng(0)
        self.frame: ProjectiveFrame | None = None
        self.P_initial = self.P_desired = self.points = None
        self.selected: np.ndarray | None = None
        self._ransac = False
        #: the last camera resected from enough points (frame coordinates), and the steps since
        self._P_last: np.ndarray | None = None
        self.hidden_steps = 0

    def start(self, initial, desired, auxiliary=()):
        views = {"initial": initial, "desired": desired}
        views.update({f"auxiliary {k}": v for k, v in enumerate(auxiliary)})
        check_distinct_points(type(self).__name__, views, self.min_points)
        self._rng = np.random.default_rng(0)  # RANSAC samples: the same in every run
        self.last_inliers = None
        self._P_last, self.hidden_steps = None, 0
        self.check_not_planar(initial, desired, auxiliary)
        frame = projective_frame(initial, desired, auxiliary, self.config.refine_iterations)
        self.frame = frame
        self.points = frame.points
        # the resection of the current camera: RANSAC, or for 'auto' from 8 points on
        self._ransac = self.config.robust == "ransac" or (self.config.robust == "auto" and len(frame.points) >= 8)
        if self.config.coordinates == "normalized":
            self._N_initial = hartley_normalization(np.asarray(initial, float))[1]
            self._N_current = hartley_normalization(np.asarray(desired, float))[1]
        else:
            self._N_initial = self._N_current = np.eye(3)
        self.P_initial = self._N_initial @ frame.initial
        self.P_desired = self._N_current @ frame.desired
        self.fix_frame()
        full_desired = self.values(self.P_desired)
        full_views = [self.values(self.camera(np.asarray(v, float))) for v in (initial, *auxiliary)]
        self.selected = self.select_elements([full_views[0], full_desired, *full_views[1:]])
        self._all_selected = self.selected.size == full_desired.size
        return full_desired[self.selected]

    #: what the refusal of a flat target advises instead
    planar_advice = (
        "use feature 'homography' (fitted directly to the points of a flat target) or 'image-points', "
        "or a target that is not flat"
    )
    #: what a flat target leaves undetermined, for the refusal's message
    planar_undetermined = "the multi-view geometry of (initial, current, desired)"

    def check_not_planar(self, initial, desired, auxiliary) -> None:
        """Raise DegenerateGeometryError when the teaching views show a flat target.

        With at least one auxiliary view (a camera moved from the initial
        one), views related to the desired one by homographies within
        :data:`PLANAR_TOLERANCE_PX` are those of a planar scene.
        """
        if not len(auxiliary):
            return  # two views cannot tell a flat target from a goal that is a pure rotation
        residual = planar_residual_px(desired, [initial, *auxiliary])
        if residual <= PLANAR_TOLERANCE_PX:
            raise DegenerateGeometryError(
                f"{type(self).__name__}: the target is planar: every teaching view (initial and "
                f"{len(auxiliary)} auxiliary) is related to the desired one by a homography (largest RMS "
                f"transfer error {residual:.2g} px <= {PLANAR_TOLERANCE_PX} px). A planar scene leaves "
                f"{self.planar_undetermined} undetermined by these points, so no projective frame can be "
                f"fixed; {self.planar_advice}."
            )

    def fix_frame(self) -> None:
        """Precompute what depends only on the fixed frame (hook for subclasses)."""

    def select_elements(self, full_views: list[np.ndarray]) -> np.ndarray:
        """Indices of the elements used as features, given every element in
        the initial, desired and auxiliary views (in that order); all by default."""
        return np.arange(full_views[0].size)

    def camera(self, current: np.ndarray) -> np.ndarray:
        """The current camera ``(3, 4)`` in the frame and feature coordinates, resected from the visible points."""
        if self.points is None:
            raise DegenerateGeometryError(f"{type(self).__name__}: call start() before compute()")
        current = np.asarray(current, dtype=float)
        if current.shape != self.points.shape[:1] + (2,):
            raise ValueError(
                f"{type(self).__name__}: expected current points of shape ({self.points.shape[0]}, 2), got {current.shape}"
            )
        robust = self._ransac
        if not robust:
            flat = current.ravel()
            # x . x is finite exactly when x is (barring overflow, where the elementwise test decides)
            if math.isfinite(flat.dot(flat)) or np.isfinite(flat).all():
                self.last_inliers = None
                self._P_last, self.hidden_steps = self.frame.camera(current), 0
                return self._N_current @ self._P_last
        visible = np.isfinite(current).all(axis=1)
        if visible.sum() < self.min_points:
            return self._N_current @ self._camera_hidden(current, visible)
        if not robust:
            self.last_inliers = visible
            P = self.frame.camera(current, visible)
        else:
            P, self.last_inliers = self._ransac_camera(current, visible)
        self._P_last, self.hidden_steps = P, 0
        return self._N_current @ P

    def _camera_hidden(self, current: np.ndarray, visible: np.ndarray) -> np.ndarray:
        """The camera (frame coordinates) of a view with one point too few, held by continuity, or LostFeaturesError."""
        lost = np.flatnonzero(~visible).tolist()
        message = (
            f"{type(self).__name__}: points {lost} are missing; {int(visible.sum())} remain "
            f"but at least {self.min_points} are needed"
        )
        if visible.sum() < self.min_points - 1 or self._P_last is None:
            raise LostFeaturesError(message)
        if self.hidden_steps >= self.config.max_hidden_steps:
            raise LostFeaturesError(f"{message} (for {self.hidden_steps + 1} steps running)")
        # where the hidden point should be: where the last camera resected imaged it
        P = self.frame.camera_near(current, visible, _project(self._P_last, self.frame.points[~visible][0]))
        self.last_inliers = visible
        self._P_last = P
        self.hidden_steps += 1
        return P

    def _errors(self, P: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Reprojection distance ``(N,)`` px of every point under camera ``P`` (inf where not seen)."""
        h = self.frame.points @ P.T
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.linalg.norm(h[:, :2] / h[:, 2:3] - current, axis=1)
        return np.where(np.isfinite(d), d, np.inf)

    def _ransac_camera(self, current: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The camera resected from the largest set of points consistent within ``inlier_threshold_px``, and that set."""
        c = self.config
        frame, threshold = self.frame, c.inlier_threshold_px
        P = frame.camera(current, visible)
        inliers = visible & (self._errors(P, current) <= threshold)
        if inliers.sum() == visible.sum():
            return P, inliers
        index = np.flatnonzero(visible)
        best, needed, k = inliers, c.ransac_iterations, 0
        while k < min(needed, c.ransac_iterations):
            k += 1
            sample = np.zeros_like(visible)
            sample[self._rng.choice(index, self.min_points, replace=False)] = True
            try:
                candidate = visible & (self._errors(frame.camera(current, sample), current) <= threshold)
            except DegenerateGeometryError:
                continue
            if candidate.sum() > best.sum():
                best = candidate
                share = best.sum() / index.size
                needed = int(np.ceil(np.log(0.01) / np.log(max(1e-12, 1.0 - share**self.min_points)))) if share < 1 else 0
        if best.sum() < self.min_points:
            raise DegenerateGeometryError(
                f"{type(self).__name__}: no {self.min_points} of the {index.size} visible points agree on a camera "
                f"within {threshold} px (best {int(best.sum())})"
            )
        for _ in range(2):  # refit on the consensus, then re-classify every point against the refit
            P = frame.camera(current, best)
            refit = visible & (self._errors(P, current) <= threshold)
            if refit.sum() < self.min_points or np.array_equal(refit, best):
                break
            best = refit
        return P, best

    @abstractmethod
    def values(self, P_current: np.ndarray) -> np.ndarray:
        """Every element ``(K,)`` of the feature for the current camera."""

    def compute(self, initial, current, desired):
        values = self.values(self.camera(current))
        return values if self._all_selected else values[self.selected]

    def view_features(self, initial, views, desired):
        """Features of virtual views: each camera resected from every point by least squares.

        A virtual view has no wrong correspondences and no hidden points; it
        leaves the tracked camera, the inliers and the RANSAC stream of the
        loop's views as they were.
        """
        if self.points is None:
            raise DegenerateGeometryError(f"{type(self).__name__}: call start() before view_features()")
        out = []
        for v in views:
            v = np.asarray(v, dtype=float)
            if v.shape != self.points.shape[:1] + (2,) or not np.isfinite(v).all():
                raise ValueError(
                    f"{type(self).__name__}: a virtual view must be finite points of shape "
                    f"({self.points.shape[0]}, 2), got shape {v.shape}"
                )
            values = self.values(self._N_current @ self.frame.camera(v))
            out.append(values if self._all_selected else values[self.selected])
        return out
