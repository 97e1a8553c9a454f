"""Pinhole camera projecting scene points, with optional seeded pixel noise."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.interfaces import Camera, Observation, Scene
from uvservo.math.projection import intrinsic_matrix, project_points

__all__ = ["PinholeCamera", "PinholeCameraConfig"]


class PinholeCameraConfig(ComponentConfig):
    focal_length_px: float = Field(800.0, gt=0)
    image_width_px: int = Field(1000, gt=0)
    image_height_px: int = Field(1000, gt=0)
    principal_point_px: tuple[float, float] | None = Field(None, description="default: the image centre")
    noise_std_px: float = Field(0.0, ge=0, description="std of Gaussian pixel noise added to every point")
    min_depth_m: float = Field(1e-3, gt=0, description="points nearer than this (or behind) are missing")


class PinholeCamera(Camera):
    """Projects points with ``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``.

    Points outside the image or behind the camera are reported missing (NaN).
    Noise is drawn from a generator seeded by :meth:`reset`.
    """

    Config = PinholeCameraConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        cx, cy = c.principal_point_px or (c.image_width_px / 2.0, c.image_height_px / 2.0)
        self.K = intrinsic_matrix(c.focal_length_px, cx, cy)
        self._size = np.array([c.image_width_px, c.image_height_px], dtype=float)
        self._rng = np.random.default_rng(0)

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.config.image_width_px, self.config.image_height_px)

    def reset(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def observe(self, T_world_cam: np.ndarray, scene: Scene) -> Observation:
        c = self.config
        xy = project_points(self.K, T_world_cam, scene.points_world, c.min_depth_m)
        if c.noise_std_px > 0:
            xy = xy + self._rng.normal(0.0, c.noise_std_px, xy.shape)
        outside = ((xy < 0.0) | (xy > self._size)).any(axis=1)
        if outside.any():
            xy[outside] = np.nan
        return Observation(image_size=self.image_size, points=xy, ids=scene.ids)
