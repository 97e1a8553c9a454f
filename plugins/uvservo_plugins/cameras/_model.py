"""What the point and image cameras share: the pinhole model and the seeded noise (not a component)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.interfaces import Camera
from uvservo.math.projection import intrinsic_matrix
from uvservo.sim import SimulatedCamera

__all__ = ["PinholeModelConfig", "PinholeModelCamera"]


class PinholeModelConfig(ComponentConfig):
    focal_length_px: float = Field(800.0, gt=0)
    image_width_px: int = Field(1000, gt=0)
    image_height_px: int = Field(1000, gt=0)
    principal_point_px: tuple[float, float] | None = Field(None, description="default: the image centre")
    min_depth_m: float = Field(1e-3, gt=0, description="points nearer than this (or behind) are not seen")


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
        self._rng = np.random.default_rng(0)

    @property
    def image_size(self) -> tuple[int, int]:
        return (self.config.image_width_px, self.config.image_height_px)

    def reseed(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)
