"""Stacked pixel coordinates: the classical uncalibrated IBVS feature."""

from __future__ import annotations

import numpy as np

from uvservo.config import ComponentConfig
from uvservo.errors import LostFeaturesError
from uvservo.interfaces import ProjectiveFeature

from ._distinct import check_distinct_points

__all__ = ["ImagePointsFeature", "ImagePointsFeatureConfig"]


class ImagePointsFeatureConfig(ComponentConfig):
    pass


class ImagePointsFeature(ProjectiveFeature):
    """``s = [u1, v1, u2, v2, ...] (2N,)`` of the current view, pixels.

    The teaching views must hold at least :attr:`min_distinct` distinct
    points: fewer do not fix the camera pose, so reaching ``s_desired`` would
    not mean reaching the goal.
    """

    Config = ImagePointsFeatureConfig
    #: fewest distinct points whose images fix the camera pose (four coplanar or not)
    min_distinct = 4

    def start(self, initial: np.ndarray, desired: np.ndarray, auxiliary=()) -> np.ndarray:
        check_distinct_points(type(self).__name__, {"initial": initial, "desired": desired}, self.min_distinct)
        return super().start(initial, desired, auxiliary)

    def compute(self, initial: np.ndarray, current: np.ndarray, desired: np.ndarray) -> np.ndarray:
        current = np.asarray(current, dtype=float)
        if current.ndim != 2 or current.shape[1] != 2:
            raise ValueError(f"{type(self).__name__} expects current points of shape (N, 2), got {current.shape}")
        lost = np.flatnonzero(~np.all(np.isfinite(current), axis=1))
        if lost.size:
            raise LostFeaturesError(f"{type(self).__name__}: points {lost.tolist()} are missing from the current view")
        return current.reshape(-1)
