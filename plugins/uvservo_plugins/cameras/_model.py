"""What the point and image cameras share: the pinhole model and the seeded noise (not a component)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.interfaces import Camera
from uvservo.math.projection import intrinsic_matrix
from uvservo.sim import SimulatedCamera

__all__ = ["PinholeModelConfig", "OutlierConfig", "PinholeModelCamera"]


class PinholeModelConfig(ComponentConfig):
    focal_length_px: float = Field(800.0, gt=0)
    image_width_px: int = Field(1000, gt=0)
    image_height_px: int = Field(1000, gt=0)
    principal_point_px: tuple[float, float] | None = Field(None, description="default: the image centre")
    min_depth_m: float = Field(1e-3, gt=0, description="points nearer than this (or behind) are not seen")


class OutlierConfig(PinholeModelConfig):
    outlier_fraction: float = Field(
        0.0,
        ge=0,
        lt=1,
        description="probability that a point of a frame is replaced by a uniformly random image location "
        "(a wrong correspondence); seeded",
    )


class PinholeModelCamera(SimulatedCamera, Camera):
    """``K = [[f, 0, cx], [0, f, cy], [0, 0, 1]]``, image size, and a generator seeded by :meth:`reseed`.

    A simulated camera: :meth:`capture` renders the scene of the world it is attached to.
    """

    Config = PinholeModelConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        cx, cy = c.principal_point_px or (c.image_width_px / 2.0, c.image_height_px / 2.0)
        self.K = intrinsic_matrix(c.focal_length_px, cx, cy)
        self._size = np.array([c.image_width_px, c.image_height_px], dtype=float)
        self.reseed(0)

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.config.image_width_px, self.config.image_height_px)

    def reseed(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)
        # outliers draw from their own stream: turning them on leaves the pixel noise as it was
        self._outlier_rng = np.random.default_rng(None if seed is None else [seed, 1])

    def _with_outliers(self, xy: np.ndarray) -> np.ndarray:
        """``xy (N, 2)`` with each row, with probability ``outlier_fraction``, moved to a uniformly random pixel."""
        p = getattr(self.config, "outlier_fraction", 0.0)
        if p <= 0.0:
            return xy
        rng = self._outlier_rng
        hit = rng.random(len(xy)) < p
        where = rng.random((len(xy), 2)) * self._size
        if hit.any():
            xy = xy.copy()
            xy[hit] = where[hit]
        return xy
