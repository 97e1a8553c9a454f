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

from abc import abstractmethod
from typing import Literal

import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.errors import DegenerateGeometryError, LostFeaturesError
from uvservo.geometry.frame import ProjectiveFrame, projective_frame
from uvservo.geometry.normalization import hartley_normalization
from uvservo.interfaces import ProjectiveFeature

from ._distinct import check_distinct_points

__all__ = ["FrameFeatureConfig", "FrameFeature"]


class FrameFeatureConfig(ComponentConfig):
    refine_iterations: int = Field(
        10, ge=0, description="alternations of resection and triangulation when fixing the frame"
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
        self.frame: ProjectiveFrame | None = None
        self.P_initial = self.P_desired = self.points = None
        self.selected: np.ndarray | None = None

    def start(self, initial, desired, auxiliary=()):
        views = {"initial": initial, "desired": desired}
        views.update({f"auxiliary {k}": v for k, v in enumerate(auxiliary)})
        check_distinct_points(type(self).__name__, views, self.min_points)
        frame = projective_frame(initial, desired, auxiliary, self.config.refine_iterations)
        self.frame = frame
        self.points = frame.points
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
        if current.shape != (self.points.shape[0], 2):
            raise ValueError(
                f"{type(self).__name__}: expected current points of shape ({self.points.shape[0]}, 2), got {current.shape}"
            )
        if np.isfinite(current).all():
            return self._N_current @ self.frame.camera(current)
        visible = np.isfinite(current).all(axis=1)
        if visible.sum() < self.min_points:
            lost = np.flatnonzero(~visible).tolist()
            raise LostFeaturesError(
                f"{type(self).__name__}: points {lost} are missing; {int(visible.sum())} remain "
                f"but at least {self.min_points} are needed"
            )
        return self._N_current @ self.frame.camera(current, visible)

    @abstractmethod
    def values(self, P_current: np.ndarray) -> np.ndarray:
        """Every element ``(K,)`` of the feature for the current camera."""

    def compute(self, initial, current, desired):
        values = self.values(self.camera(current))
        return values if self._all_selected else values[self.selected]
