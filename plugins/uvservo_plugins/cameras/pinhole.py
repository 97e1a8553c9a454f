"""Pinhole camera projecting scene points, with optional seeded pixel noise."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.interfaces import Observation
from uvservo.sim import Scene
from uvservo.math.projection import project_points

from ._model import OutlierConfig, PinholeModelCamera

__all__ = ["PinholeCamera", "PinholeCameraConfig"]


class PinholeCameraConfig(OutlierConfig):
    noise_std_px: float = Field(0.0, ge=0, description="std of Gaussian pixel noise added to every point")


class PinholeCamera(PinholeModelCamera):
    """Projects points with ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``.

    Points outside the image or behind the camera are reported missing (NaN).
    With ``distortion`` set, each projection is then moved where the lens puts
    it (:func:`uvservo.math.distortion.distort_pixels`), before the noise;
    a point beyond the radial model's fold is missing.
    Noise and outliers (``outlier_fraction``: a point replaced by a uniformly
    random image location) are drawn from generators seeded by :meth:`reseed`.
    """

    Config = PinholeCameraConfig

    def render(self, T_world_cam: np.ndarray, scene: Scene) -> Observation:
        c = self.config
        xy = project_points(self.K, T_world_cam, scene.points_world, c.min_depth_m)
        if self._lens is not None:
            xy = self._distorted(xy)
        if c.noise_std_px > 0:
            xy = xy + self._rng.normal(0.0, c.noise_std_px, xy.shape)
        xy = self._with_outliers(xy)
        # the usual view, every point inside: two reductions decide it (NaN, a point behind, fails them too)
        if xy.size and not (float(xy.min()) >= 0.0 and float((xy - self._size).max()) <= 0.0):
            outside = ((xy < 0.0) | (xy > self._size)).any(axis=1)
            if outside.any():
                xy[outside] = np.nan
        return Observation(image_size=self.image_size, points=xy, ids=scene.ids)
