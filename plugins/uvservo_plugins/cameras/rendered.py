"""A camera that renders the target as an image of marker discs.

Each target point is a filled disc drawn at its pinhole projection, with a
grey level that encodes its id (like coloured markers), anti-aliased at
1/16 px so that the image changes continuously with the pose. Optional
seeded Gaussian image noise. The image is what a feature extractor such as
``blobs`` has to find the points in.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import Field

from uvservo.interfaces import Observation
from uvservo.sim import Scene
from uvservo.math.projection import project_points

from ._model import OutlierConfig, PinholeModelCamera

__all__ = ["RenderedCamera", "RenderedCameraConfig", "marker_level", "marker_levels"]

_SHIFT = 4  # sub-pixel bits of cv2's drawing: 1/16 px
_MIN_LEVEL = 40  # darker markers drown in the detector's threshold and anti-aliasing


def marker_level(point_id: int, first_level: int, level_step: int) -> int:
    """Grey level of the marker of ``point_id``: ids count down from the brightest."""
    return first_level - level_step * int(point_id)


def marker_levels(ids: np.ndarray, first_level: int, level_step: int, camera: str) -> list[int]:
    """Grey levels of the markers of ``ids``; ValueError naming the usable ids when one does not fit."""
    levels = [marker_level(int(i), first_level, level_step) for i in ids]
    if min(levels, default=255) < _MIN_LEVEL or (len(ids) and int(np.min(ids)) < 0):
        raise ValueError(
            f"the {camera} camera encodes ids as grey levels: ids must be 0..{(first_level - _MIN_LEVEL) // level_step} "
            f"(got {int(np.min(ids))}..{int(np.max(ids))}); use a smaller level_step"
        )
    return levels


class RenderedCameraConfig(OutlierConfig):
    marker_radius_px: float = Field(6.0, gt=0.5, description="radius of each marker disc")
    first_level: int = Field(250, ge=1, le=255, description="grey level of the marker of id 0 (the brightest)")
    level_step: int = Field(12, ge=1, description="grey-level step down between consecutive ids")
    image_noise_std: float = Field(0.0, ge=0, description="std of Gaussian noise added to every pixel, grey levels")


class RenderedCamera(PinholeModelCamera):
    """Renders marker discs; the observation carries the image only."""

    Config = RenderedCameraConfig

    def render(self, T_world_cam: np.ndarray, scene: Scene) -> Observation:
        c = self.config
        levels = marker_levels(scene.ids, c.first_level, c.level_step, "rendered")
        image = np.zeros((c.image_height_px, c.image_width_px), dtype=np.uint8)
        # an outlier is the marker drawn at a random place: a detector finds it there
        xy = self._with_outliers(project_points(self.K, T_world_cam, scene.points_world, c.min_depth_m))
        scale = 1 << _SHIFT
        radius = int(round(c.marker_radius_px * scale))
        for (u, v), level in zip(xy, levels):
            if not (np.isfinite(u) and np.isfinite(v)):
                continue
            if -c.marker_radius_px <= u <= c.image_width_px + c.marker_radius_px and -c.marker_radius_px <= v <= c.image_height_px + c.marker_radius_px:
                # cv2 pixel centres are at integers; ours at +0.5
                centre = (int(round((u - 0.5) * scale)), int(round((v - 0.5) * scale)))
                cv2.circle(image, centre, radius, level, thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
        if c.image_noise_std > 0:
            noisy = image.astype(float) + self._rng.normal(0.0, c.image_noise_std, image.shape)
            image = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return Observation(image_size=self.image_size, image=image, ids=scene.ids.copy())
