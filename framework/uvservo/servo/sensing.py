"""Sensing: camera, extractor and the point order fixed at teaching."""

from __future__ import annotations

import numpy as np

from uvservo.interfaces import Camera, FeatureExtractor, ImagePoints, Observation

from .limits import Watchdog
from .noise import robust_mean

__all__ = ["Sensing"]


class Sensing:
    """Image points ``(N, 2)`` of the camera's current view, in a fixed id order.

    The order is that of the first view extracted after :meth:`reset` (the
    initial view at teaching); later views are aligned to it, NaN rows where
    a point is missing.
    """

    def __init__(self, camera: Camera, extractor: FeatureExtractor, watchdog: Watchdog | None = None):
        self.camera, self.extractor = camera, extractor
        #: judges every capture's timestamp (``run.watchdog_s``); None: no watchdog
        self.watchdog = watchdog
        self.ids: np.ndarray | None = None
        # the ids the point order was last compared against, and their bytes
        self._ids_of: np.ndarray | None = None
        self._ids_bytes = b""
        #: the last observation captured and what was extracted from it (for images saved beside the run)
        self.last_observation: Observation | None = None
        self.last_extracted: ImagePoints | None = None

    def reset(self) -> None:
        """Start a run: forget the point order and the extractor's state."""
        self.ids = None
        self.extractor.reset()

    def points(self) -> np.ndarray:
        """Points of one capture, aligned to :attr:`ids`."""
        self.last_observation = observation = self.camera.capture()
        if self.watchdog is not None:
            self.watchdog.observe(observation.timestamp_s)
        self.last_extracted = found = self.extractor.extract(observation)
        order = self.ids
        if order is None:
            self.ids = order = np.array(found.ids, dtype=int)
        if self._ids_of is not order:
            self._ids_of, self._ids_bytes = order, order.tobytes()
        ids = found.ids
        # the usual case, the same ids in the same order: compared as bytes, a tenth of np.array_equal's cost
        if ids.dtype == order.dtype and ids.shape == order.shape and ids.tobytes() == self._ids_bytes:
            return found.xy
        return found.aligned(order)

    def frames(self, count: int) -> list[np.ndarray]:
        """``count`` captures taken standing still."""
        return [self.points() for _ in range(count)]

    def still_points(self, frames: int) -> np.ndarray:
        """Points of ``frames`` captures taken standing still, robustly averaged."""
        if frames == 1:
            return self.points()
        return robust_mean(self.frames(frames))
