"""Stacked pixel coordinates: the classical uncalibrated IBVS feature."""

from __future__ import annotations

import numpy as np

from uvservo.config import ComponentConfig
from uvservo.errors import LostFeaturesError
from uvservo.interfaces import ProjectiveFeature

__all__ = ["ImagePointsFeature", "ImagePointsFeatureConfig"]


class ImagePointsFeatureConfig(ComponentConfig):
    pass


class ImagePointsFeature(ProjectiveFeature):
    """``s = [u1, v1, u2, v2, ...] (2N,)`` of the current view, pixels."""

    Config = ImagePointsFeatureConfig

    def compute(self, initial: np.ndarray, current: np.ndarray, desired: np.ndarray) -> np.ndarray:
        current = np.asarray(current, dtype=float)
        if current.ndim != 2 or current.shape[1] != 2:
            raise ValueError(f"{type(self).__name__} expects current points of shape (N, 2), got {current.shape}")
        lost = np.flatnonzero(~np.all(np.isfinite(current), axis=1))
        if lost.size:
            raise LostFeaturesError(f"{type(self).__name__}: points {lost.tolist()} are missing from the current view")
        return current.reshape(-1)
