"""Marker detection in rendered or real images: bright discs whose grey level encodes an id."""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.interfaces import FeatureExtractor, ImagePoints, Observation

__all__ = ["BlobFeatureExtractor", "BlobFeatureExtractorConfig"]


def _median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a non-empty 1-D integer array, without np.median's per-call cost."""
    ordered = np.sort(values)
    mid = ordered.size // 2
    if ordered.size % 2:
        return float(ordered[mid])
    return (float(ordered[mid - 1]) + float(ordered[mid])) / 2.0


class BlobFeatureExtractorConfig(ComponentConfig):
    threshold: int = Field(20, ge=1, le=254, description="grey level above which a pixel belongs to a marker")
    min_area_px: int = Field(12, ge=1, description="smaller connected components are noise")
    first_level: int = Field(250, ge=1, le=255, description="grey level of the marker of id 0 (the brightest)")
    level_step: int = Field(12, ge=1, description="grey-level step down between consecutive ids")


class BlobFeatureExtractor(FeatureExtractor):
    """Finds marker discs and returns their intensity-weighted centroids.

    Connected components above ``threshold`` are markers; a marker's id is
    read from its median grey level (``first_level - level_step * id``). An
    id seen twice, or not at all, is reported missing rather than guessed.
    """

    Config = BlobFeatureExtractorConfig

    def extract(self, observation: Observation) -> ImagePoints:
        image = observation.image
        if image is None:
            raise ValueError("the 'blobs' extractor needs an observation with an image; got one without")
        image = np.asarray(image)
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        if image.dtype != np.uint8:
            raise ValueError(f"the 'blobs' extractor expects a uint8 image, got {image.dtype}")
        image = np.ascontiguousarray(image)
        c = self.config
        ids = observation.ids if observation.ids is not None else np.arange(0)
        # every marker pixel lies in the bounding box of the pixels that are not black: labelled there, the
        # components are those of the whole image, with the same pixels, boxes and areas (the markers of a
        # rendered frame fill a small part of it); the box is the whole image when the background is not black
        bx, by, bw, bh = cv2.boundingRect(image)
        region = image[by : by + bh, bx : bx + bw]
        count = 1  # the background alone, in an all-black image
        if region.size:
            # 1 where image > threshold, as (image > threshold).astype(np.uint8) but in one pass
            _, mask = cv2.threshold(region, c.threshold, 1, cv2.THRESH_BINARY)
            count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        found: dict[int, list[np.ndarray]] = {}
        for label in range(1, count):
            x, y, w, h, area = stats[label]
            if area < c.min_area_px:
                continue
            window = labels[y : y + h, x : x + w] == label
            pixels = region[y : y + h, x : x + w]
            x, y = x + bx, y + by  # in the image
            patch = pixels * window.astype(float)
            # the median is the interior's level: robust to noise and to the anti-aliased rim
            level = _median(pixels[window])
            pid = int(round((c.first_level - level) / c.level_step))
            total = patch.sum()
            # the products with the column and row of every pixel, as with np.mgrid, by broadcasting
            xx = np.arange(x, x + w)
            yy = np.arange(y, y + h)[:, None]
            # pixel centres at +0.5: the projection convention of the cameras
            centre = np.array([(patch * xx).sum() / total + 0.5, (patch * yy).sum() / total + 0.5])
            found.setdefault(pid, []).append(centre)
        xy = np.full((len(ids), 2), np.nan)
        for row, pid in enumerate(ids):
            hits = found.get(int(pid), [])
            if len(hits) == 1:
                xy[row] = hits[0]
        return ImagePoints(xy=xy, ids=np.asarray(ids, dtype=int))
