"""The camera's view as PNG files, with the detected points and their goals drawn (``uvservo run --save-images``).

:class:`ImageSaver` is an observer of a simulated run
(:func:`uvservo.sim.simulate`, :meth:`uvservo.Pipeline.run`): at every
``every``-th observed step it takes the camera's last observation (the
image of an image camera such as ``rendered`` or ``pybullet-camera``; for a
point camera such as ``pinhole``, an image drawn from its points) and the
points the extractor found, and writes ``step_<k>.png``. Files go through
:func:`uvservo.output.write_file` (atomic, never through a link); an image
that cannot be written (a full disk, a file-size limit) is listed in
:attr:`ImageSaver.failed` and ends the saving, never the run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from uvservo.interfaces import ImagePoints, Observation
from uvservo.errors import OutputError
from uvservo.output import write_file

__all__ = ["ImageSaver", "points_image", "annotate"]

_DETECTED = (60, 220, 60)  # BGR green
_GOAL = (60, 60, 255)  # BGR red
_LINK = (0, 200, 255)  # BGR amber


def points_image(points: np.ndarray, image_size: tuple[int, int], radius_px: float = 5.0) -> np.ndarray:
    """A grey image ``(H, W) uint8`` of ``points (N, 2)`` pixels drawn as discs (NaN rows skipped)."""
    w, h = image_size
    image = np.zeros((h, w), dtype=np.uint8)
    for u, v in np.asarray(points, dtype=float).reshape(-1, 2):
        if np.isfinite(u) and np.isfinite(v):
            cv2.circle(image, (int(round((u - 0.5) * 16)), int(round((v - 0.5) * 16))), int(radius_px * 16), 200, -1, cv2.LINE_AA, 4)
    return image


def _point(xy) -> tuple[int, int]:
    # our pixel centres are at +0.5, cv2's at integers
    return int(round((xy[0] - 0.5) * 16)), int(round((xy[1] - 0.5) * 16))


def annotate(image: np.ndarray, detected: np.ndarray, ids: np.ndarray, goals: np.ndarray | None, caption: str = "") -> np.ndarray:
    """A colour copy ``(H, W, 3) uint8`` of ``image`` with the detected points (green circles, with ids), their goals
    (red crosses) and a line from each point to its goal.

    ``detected (N, 2)`` pixels, NaN where missing; ``goals (N, 2)`` in the same order, or None.
    """
    img = np.asarray(image)
    if img.ndim == 2:
        out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    else:
        out = cv2.cvtColor(img[:, :, :3], cv2.COLOR_RGB2BGR)
    scale = max(1.0, min(out.shape[:2]) / 500.0)
    r = int(8 * scale * 16)
    thick = max(1, int(round(scale)))
    detected = np.asarray(detected, dtype=float).reshape(-1, 2)
    if goals is not None:
        goals = np.asarray(goals, dtype=float).reshape(-1, 2)
        for p, g in zip(detected, goals):
            if np.all(np.isfinite(p)) and np.all(np.isfinite(g)):
                cv2.line(out, _point(p), _point(g), _LINK, thick, cv2.LINE_AA, 4)
        for g in goals:
            if np.all(np.isfinite(g)):
                cv2.drawMarker(out, (int(round(g[0] - 0.5)), int(round(g[1] - 0.5))), _GOAL, cv2.MARKER_CROSS, int(18 * scale), thick + 1)
    for p, i in zip(detected, ids):
        if np.all(np.isfinite(p)):
            cv2.circle(out, _point(p), r, _DETECTED, thick, cv2.LINE_AA, 4)
            cv2.putText(out, str(int(i)), (int(p[0] + 10 * scale), int(p[1] - 10 * scale)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.45 * scale, _DETECTED, thick, cv2.LINE_AA)
    legend = [(caption, (230, 230, 230)), ("o detected point", _DETECTED), ("+ goal", _GOAL)]
    for row, (text, colour) in enumerate(t for t in legend if t[0]):
        cv2.putText(out, text, (int(8 * scale), int((20 + 18 * row) * scale)), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, colour, thick, cv2.LINE_AA)
    return out


def _view(observation: Observation) -> np.ndarray:
    if observation.image is not None:
        return observation.image
    if observation.points is not None:
        return points_image(observation.points, observation.image_size)
    w, h = observation.image_size
    return np.zeros((h, w), dtype=np.uint8)


class ImageSaver:
    """Observer writing the camera's view every ``every`` observed steps into ``directory`` as ``step_<k>.png``.

    Call :meth:`finish` after the run to write the last step too.

    Parameters
    ----------
    directory : where the PNG files go (created)
    every : steps between images (1: every step)
    write : callable, optional
        ``write(name, png_bytes) -> bool`` puts one file in place and says
        whether it could (:meth:`uvservo.output.OutputDir.write`, which keeps
        the reason itself); default :func:`uvservo.output.write_file` into
        ``directory``.

    Attributes
    ----------
    written : list of Path
        The images written.
    failed : list of str
        What could not be written, and why when ``write`` is the default.
        Saving stops at the first failure; :attr:`skipped` counts the images
        not attempted after it.
    """

    def __init__(self, directory: str | Path, every: int, write: Callable[[str, bytes], bool] | None = None):
        if every < 1:
            raise ValueError(f"images are saved every EVERY >= 1 steps, got {every}")
        self.directory = Path(directory)
        self.every = int(every)
        self.written: list[Path] = []
        self.failed: list[str] = []
        self.skipped = 0
        self._write_file = write or self._write_here
        self._last: tuple | None = None

    def __call__(self, k, servo, world, record) -> None:
        observation = servo.sensing.last_observation
        found: ImagePoints | None = servo.sensing.last_extracted
        if observation is None:
            return
        ids = servo.sensing.ids if servo.sensing.ids is not None else (found.ids if found is not None else np.empty(0, int))
        detected = found.aligned(ids) if found is not None else np.empty((0, 2))
        self._last = (k, observation, detected.copy(), np.asarray(ids).copy(), record.points_desired)
        if k % self.every == 0:
            self._write(*self._last)

    def finish(self) -> list[Path]:
        """Write the last observed step unless it was written; the paths of every image written."""
        if self._last is not None and self._last[0] % self.every != 0:
            self._write(*self._last)
        return self.written

    def _write(self, k, observation, detected, ids, goals) -> None:
        name = f"step_{k:05d}.png"
        if self.failed:
            self.skipped += 1
            return
        image = annotate(_view(observation), detected, ids, goals, caption=f"step {k}")
        ok, png = cv2.imencode(".png", image)
        if not ok:
            self.failed.append(f"{name} (the image could not be encoded as PNG)")
        elif self._write_file(name, png.tobytes()):
            self.written.append(self.directory / name)
        elif not self.failed:  # a writer that keeps no reason of its own
            self.failed.append(name)

    def _write_here(self, name: str, data: bytes) -> bool:
        try:
            write_file(self.directory, name, data)
        except OutputError as err:
            self.failed.append(str(err))
            return False
        return True
