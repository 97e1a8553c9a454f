"""A camera that renders the target as an image of marker discs.

Each target point is a filled disc drawn at its pinhole projection, with a
grey level that encodes its id (like coloured markers), anti-aliased at
1/16 px so that the image changes continuously with the pose. With
``distortion`` set, the discs are drawn on the ideal pinhole image and that
image is warped as the lens would warp it (``cv2.remap``, bilinear, from the
inverse distortion: :class:`~uvservo_plugins.cameras._model.LensWarp`), so
each marker is the lens's image of a disc. Optional seeded Gaussian image
noise, added last. The image is what a feature extractor such as
``blobs`` has to find the points in.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import Field

from uvservo.interfaces import Observation
from uvservo.sim import Scene
from uvservo.math.projection import project_points

from ._model import OutlierConfig, PinholeModelCamera, lens_warp

__all__ = ["RenderedCamera", "RenderedCameraConfig", "marker_level", "marker_levels"]

_SHIFT = 4  # sub-pixel bits of cv2's drawing: 1/16 px
_MIN_LEVEL = 40  # darker markers drown in the detector's threshold and anti-aliasing
# through a lens the discs are drawn at twice the resolution: their edges stay sharp through the warp's
# interpolation, so that the grey level of a marker's interior (its id) survives down to 5 px of radius
_CANVAS_SCALE = 2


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
        # an outlier is the marker drawn at a random place: a detector finds it there
        xy = self._with_outliers(project_points(self.K, T_world_cam, scene.points_world, c.min_depth_m))
        if self._lens is None:
            image = np.zeros((c.image_height_px, c.image_width_px), dtype=np.uint8)
            scale = 1 << _SHIFT
            radius = int(round(c.marker_radius_px * scale))
            for (u, v), level in zip(xy, levels):
                if not (np.isfinite(u) and np.isfinite(v)):
                    continue
                if -c.marker_radius_px <= u <= c.image_width_px + c.marker_radius_px and -c.marker_radius_px <= v <= c.image_height_px + c.marker_radius_px:
                    # cv2 pixel centres are at integers; ours at +0.5
                    centre = (int(round((u - 0.5) * scale)), int(round((v - 0.5) * scale)))
                    cv2.circle(image, centre, radius, level, thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
        else:
            warp = lens_warp(self.K, self._lens, c.image_width_px, c.image_height_px, canvas_scale=_CANVAS_SCALE)
            x0, y0, _, _ = warp.canvas
            canvas = np.zeros(warp.canvas_shape, dtype=np.uint8)
            drawn = _draw_discs(canvas, xy, levels, c.marker_radius_px, x0, y0, _CANVAS_SCALE)
            # only the pixels the lens brings the discs to: each disc's square, 3 px wider than the disc
            # (the anti-aliased rim and the bilinear reads), through the lens
            half = c.marker_radius_px + 3.0
            boxes = warp.output_boxes([(u - half, v - half, u + half, v + half) for u, v in drawn])
            image = warp.apply(canvas, [b for b in boxes if b is not None])
        if c.image_noise_std > 0:
            noisy = image.astype(float) + self._rng.normal(0.0, c.image_noise_std, image.shape)
            image = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return Observation(image_size=self.image_size, image=image, ids=scene.ids.copy())


def _draw_discs(
    image: np.ndarray, xy: np.ndarray, levels: list[int], radius_px: float, x0: int, y0: int, scale: int
) -> list[tuple[float, float]]:
    """Draw the marker discs at pixels ``xy (N, 2)`` of the ideal image into a lens's canvas ``image``, whose
    pixel ``(0, 0)`` is the ideal image's ``(x0, y0)`` and which has ``scale`` pixels to one of the ideal image
    each way; points not finite are skipped. The ``(u, v)`` drawn, pixels of the ideal image."""
    drawn = []
    height, width = image.shape
    shift = 1 << _SHIFT
    radius = int(round(scale * radius_px * shift))
    for (u, v), level in zip(xy, levels):
        if not (np.isfinite(u) and np.isfinite(v)):
            continue
        if -radius_px <= u - x0 <= width / scale + radius_px and -radius_px <= v - y0 <= height / scale + radius_px:
            drawn.append((u, v))
            # cv2 pixel centres are at integers; ours at +0.5
            centre = (int(round((scale * (u - x0) - 0.5) * shift)), int(round((scale * (v - y0) - 0.5) * shift)))
            cv2.circle(image, centre, radius, level, thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
    return drawn
