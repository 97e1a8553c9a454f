"""A video of a servo run: the camera's view with the tracked points, their goals, their paths, the error and the step.

Two ways to make one, drawing the same frames:

- :class:`VideoWriter` is an observer of a run (:meth:`uvservo.Pipeline.run`,
  :func:`uvservo.sim.simulate`), called as ``observer(k, servo, world,
  record)`` like :class:`uvservo.images.ImageSaver`; it writes one frame per
  observed step ``k = 0, 1, ..., iterations`` and puts the file in place at
  :meth:`VideoWriter.finish`;
- :func:`video_from_record` makes one from a run's directory: its
  ``record.npz`` and, where ``--save-images`` kept them, ``images/step_<k>.png``.

Each frame is the camera's image (a black canvas of the image size for a
point camera, which gives no image), with, for every point, its path in the
image so far (a line through its positions at steps ``0..k``), its position
at step ``k`` (a green circle, with its id) and its goal (a red cross), and
a banner at the bottom: the step, the image error (the largest distance of
a point from its goal, px, as :attr:`~uvservo.record.ServoRecord.final_image_error_px`
gives for the last step) and the feature error ``|s - s_desired|``.

Files are written through ``cv2.VideoWriter``, chosen by the file's suffix:
``.mp4`` (codec ``mp4v``) or ``.avi`` (Motion JPEG, ``MJPG``), the two that
opencv-python-headless writes without further libraries. The codecs take
even sizes only: a frame of odd width or height gets one black column or
row more. The video is written to a temporary file beside the target
(``.<name>.<pid>.tmp<suffix>``, the suffix choosing the container) and
renamed into place when it is complete, so the target is the whole video or
absent; a link at the target is replaced, never followed.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from uvservo.errors import OutputError

__all__ = ["CODECS", "VideoWriter", "draw_frame", "image_error_px", "video_from_record"]

#: the codec of each file suffix that can be written, as a fourcc
CODECS = {".mp4": "mp4v", ".avi": "MJPG"}

_POINT = (60, 220, 60)  # BGR green
_GOAL = (60, 60, 255)  # BGR red
_PATH = (255, 190, 60)  # BGR light blue
_TEXT = (235, 235, 235)
_BANNER = (40, 40, 40)
_SHIFT = 4  # sub-pixel bits of cv2's drawing: 1/16 px
_STEP_PNG = re.compile(r"^step_(\d+)\.png$")


def _codec(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in CODECS:
        writable = ", ".join(f"{s} ({c})" for s, c in CODECS.items())
        raise ValueError(f"a run video is written as {writable}; got {str(path)!r} (suffix {path.suffix or 'none'!r})")
    return CODECS[suffix]


def _xy(p) -> tuple[int, int]:
    # our pixel centres are at +0.5, cv2's at integers
    return int(round((p[0] - 0.5) * (1 << _SHIFT))), int(round((p[1] - 0.5) * (1 << _SHIFT)))


def _colour(image: np.ndarray | None, image_size: tuple[int, int]) -> np.ndarray:
    """A BGR copy ``(H, W, 3) uint8`` of the camera's ``image`` (grey or RGB), or a black canvas of ``image_size``."""
    if image is None:
        w, h = image_size
        return np.zeros((h, w, 3), dtype=np.uint8)
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    return cv2.cvtColor(np.ascontiguousarray(img[:, :, :3]), cv2.COLOR_RGB2BGR)


def image_error_px(points: np.ndarray, goals: np.ndarray | None) -> float:
    """Largest distance, px, of ``points (N, 2)`` from ``goals (N, 2)``; NaN when a point is missing or no goals."""
    if goals is None or len(goals) == 0 or len(goals) != len(points):
        return float("nan")
    d = np.linalg.norm(np.asarray(points, float) - np.asarray(goals, float), axis=1)
    return float(np.max(d)) if np.all(np.isfinite(d)) else float("nan")


def draw_frame(
    background: np.ndarray,
    path: np.ndarray,
    ids: np.ndarray,
    goals: np.ndarray | None,
    k: int,
    feature_error: float = float("nan"),
) -> np.ndarray:
    """One frame of a run video: ``background`` with the points' paths, positions, ids and goals, and the banner.

    Parameters
    ----------
    background : (H, W, 3) uint8 array
        BGR, drawn on in place and returned.
    path : (k + 1, N, 2) array, pixels
        Every point's position at steps ``0..k`` (NaN where missing); the
        last row is the current view.
    ids : (N,) int array
        The points' ids, in the order of ``path``'s second axis.
    goals : (N, 2) array or None
        The points' goals, pixels.
    k : the step
    feature_error : ``|s - s_desired|`` at step ``k``; NaN where not known

    Returns
    -------
    (H, W, 3) uint8 array, ``background``.
    """
    out = background
    h, w = out.shape[:2]
    scale = max(1.0, min(h, w) / 500.0)
    thick = max(1, int(round(scale)))
    path = np.asarray(path, dtype=float).reshape(-1, len(ids), 2)
    for j in range(path.shape[1]):
        trail = path[:, j]
        seen = np.all(np.isfinite(trail), axis=1)
        # a missing step breaks the path: each run of visible steps is its own line
        runs = np.split(np.arange(len(trail)), np.flatnonzero(np.diff(seen.astype(int)) != 0) + 1)
        for run in runs:
            if len(run) > 1 and seen[run[0]]:
                pts = np.array([_xy(p) for p in trail[run]], dtype=np.int32)
                cv2.polylines(out, [pts], False, _PATH, thick, cv2.LINE_AA, _SHIFT)
    if goals is not None:
        for g in np.asarray(goals, dtype=float).reshape(-1, 2):
            if np.all(np.isfinite(g)):
                cv2.drawMarker(out, (int(round(g[0] - 0.5)), int(round(g[1] - 0.5))), _GOAL, cv2.MARKER_CROSS, int(18 * scale), thick + 1)
    current = path[-1] if len(path) else np.empty((0, 2))
    r = int(8 * scale * (1 << _SHIFT))
    for p, i in zip(current, ids):
        if np.all(np.isfinite(p)):
            cv2.circle(out, _xy(p), r, _POINT, thick + 1, cv2.LINE_AA, _SHIFT)
            cv2.putText(out, str(int(i)), (int(p[0] + 10 * scale), int(p[1] - 10 * scale)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.5 * scale, _POINT, thick, cv2.LINE_AA)
    err_px = image_error_px(current, goals)
    text = f"iteration {k}   image error {err_px:.2f} px" if np.isfinite(err_px) else f"iteration {k}   image error -"
    if np.isfinite(feature_error):
        text += f"   |e| {feature_error:.3g}"
    band = int(28 * scale)
    cv2.rectangle(out, (0, h - band), (w - 1, h - 1), _BANNER, -1)
    cv2.putText(out, text, (int(8 * scale), h - int(9 * scale)), cv2.FONT_HERSHEY_SIMPLEX, 0.55 * scale, _TEXT, thick, cv2.LINE_AA)
    return out


class _Writer:
    """A ``cv2.VideoWriter`` into a temporary file beside ``path``, renamed onto it by :meth:`finish`."""

    def __init__(self, path: str | Path, fps: float):
        self.path = Path(path)
        self.fourcc = _codec(self.path)
        if not (np.isfinite(fps) and 0 < fps <= 1000):
            raise ValueError(f"a run video's frame rate must be in (0, 1000] frames per second, got {fps}")
        if self.path.is_dir():
            raise OutputError(f"cannot write the video {self.path}: it is a directory", [str(self.path)])
        if not self.path.parent.is_dir():
            raise OutputError(f"cannot write the video {self.path}: its directory {self.path.parent} does not exist", [str(self.path)])
        self.fps = float(fps)
        self.tmp = self.path.parent / f".{self.path.name}.{os.getpid()}.tmp{self.path.suffix}"
        self.size: tuple[int, int] | None = None  # (width, height) of the file, even
        self.frames = 0
        self._cv: Any = None

    def write(self, frame: np.ndarray) -> None:
        h, w = frame.shape[:2]
        if self._cv is None:
            self.size = (w + w % 2, h + h % 2)
            self._cv = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*self.fourcc), self.fps, self.size)
            if not self._cv.isOpened():
                self._cv = None
                self.discard()
                raise OutputError(f"cannot write the video {self.path}: OpenCV could not open a {self.fourcc} writer "
                                  f"of {self.size[0]} x {self.size[1]} px", [str(self.path)])
        W, H = self.size
        if (w, h) != (W, H):  # the writer drops a frame of another size without a word
            canvas = np.zeros((H, W, 3), dtype=np.uint8)
            canvas[: min(h, H), : min(w, W)] = frame[:H, :W]
            frame = canvas
        self._cv.write(np.ascontiguousarray(frame))
        self.frames += 1

    def finish(self) -> Path:
        if self._cv is None:
            raise OutputError(f"cannot write the video {self.path}: the run observed no step, so it has no frame", [str(self.path)])
        self._cv.release()
        self._cv = None
        try:
            if self.tmp.stat().st_size == 0:
                raise OSError("the video writer wrote nothing (a full disk?)")
            os.replace(self.tmp, self.path)
        except OSError as err:
            self.discard()
            raise OutputError(f"cannot write the video {self.path}: {err.strerror or err}", [str(self.path)]) from None
        return self.path

    def discard(self) -> None:
        if self._cv is not None:
            self._cv.release()
            self._cv = None
        try:
            self.tmp.unlink()
        except OSError:
            pass


class VideoWriter:
    """Observer writing a video of a run into ``path``, one frame per observed step; :meth:`finish` puts it in place.

    Frame ``k`` is drawn when the run reaches step ``k + 1`` (or at
    :meth:`finish`), so that it shows step ``k``'s feature error, which the
    loop computes after calling its observers.

    Parameters
    ----------
    path : str or Path
        The video file, ``.mp4`` or ``.avi`` (:data:`CODECS`); its directory
        must exist. A ValueError names the suffixes that can be written.
    fps : float
        Frames per second of the video (steps shown per second), in (0, 1000].

    Attributes
    ----------
    frames : int
        Frames written so far.
    size : (width, height) or None
        Pixels of the video's frames (the image size made even), once the
        first frame is written.
    """

    def __init__(self, path: str | Path, fps: float = 10.0):
        self._out = _Writer(path, fps)
        self.path = self._out.path
        self._pending: tuple | None = None  # (k, background, record)

    @property
    def frames(self) -> int:
        return self._out.frames

    @property
    def size(self) -> tuple[int, int] | None:
        return self._out.size

    def __call__(self, k, servo, world, record) -> None:
        observation = servo.sensing.last_observation
        if observation is None:
            return
        self._flush()
        self._pending = (int(k), _colour(observation.image, observation.image_size), record)

    def _flush(self) -> None:
        if self._pending is None:
            return
        k, background, record = self._pending
        self._pending = None
        path = np.asarray(record.points[: k + 1], dtype=float)
        ids = record.ids if record.ids is not None else np.arange(path.shape[1] if path.ndim == 3 else 0)
        err = np.asarray(record.error[k], dtype=float) if k < len(record.error) else None
        feature_error = float(np.linalg.norm(err)) if err is not None and err.size and np.all(np.isfinite(err)) else float("nan")
        self._out.write(draw_frame(background, path, np.asarray(ids), record.points_desired, k, feature_error))

    def finish(self) -> Path:
        """Write the last frame, close the video and rename it into place; its path.

        Raises :class:`~uvservo.errors.OutputError` naming the file when it
        could not be written (no step observed, a full disk); the temporary
        file is then removed.
        """
        try:
            self._flush()
        except BaseException:
            self._out.discard()
            raise
        return self._out.finish()

    def discard(self) -> None:
        """Drop the video: close the writer and remove the temporary file (a run that is abandoned)."""
        self._pending = None
        self._out.discard()


def _image_size(run_dir: Path, images: dict[int, Path], points: np.ndarray) -> tuple[int, int]:
    """``(width, height)`` of the run's images: the config's camera, else a saved image, else the points' extent."""
    try:
        camera = json.loads((run_dir / "summary.json").read_text())["config"]["camera"]
        return int(camera["image_width_px"]), int(camera["image_height_px"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    for path in images.values():
        img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if img is not None:
            return img.shape[1], img.shape[0]
    finite = points[np.isfinite(points)] if points.size else np.empty(0)
    side = int(np.ceil(finite.max())) + 1 if finite.size else 2
    return side, side


def video_from_record(run_dir: str | Path, out_path: str | Path, fps: float = 10.0) -> Path:
    """Write a video of the run saved in ``run_dir`` into ``out_path``; its path.

    Every step of ``record.npz`` (``points``, ``points_desired``, ``ids``,
    ``error``) is one frame, drawn as :class:`VideoWriter` draws it; its
    background is ``images/step_<k>.png`` where ``--save-images`` wrote one
    (those already carry the saver's own marks), a black canvas of the image
    size (the config's camera in ``summary.json``) otherwise.

    Parameters
    ----------
    run_dir : str or Path
        A directory written by ``uvservo run --out`` (or :meth:`ServoRecord.save`).
    out_path : str or Path
        The video, ``.mp4`` or ``.avi``.
    fps : float
        Frames (steps) per second.

    Raises
    ------
    FileNotFoundError
        When ``run_dir`` holds no ``record.npz``.
    ValueError
        For a suffix that cannot be written, or a record without per-step points.
    OutputError
        When the video cannot be written.
    """
    run_dir = Path(run_dir)
    npz = run_dir / "record.npz"
    if not npz.is_file():
        raise FileNotFoundError(f"no record.npz in {run_dir}: give a directory written by 'uvservo run --out DIR'")
    writer = _Writer(out_path, fps)  # the suffix is checked before anything is read
    with np.load(npz, allow_pickle=False) as data:
        arrays = {name: data[name] for name in ("points", "points_desired", "ids", "error") if name in data.files}
    points = np.asarray(arrays.get("points", np.empty((0, 0, 2))), dtype=float)
    if points.ndim != 3 or points.shape[-1] != 2 or len(points) == 0:
        raise ValueError(f"{npz} holds no per-step points (an array 'points' of shape (steps, N, 2), got "
                         f"{points.shape}): the run ended before its first step")
    goals = arrays.get("points_desired")
    goals = np.asarray(goals, dtype=float) if goals is not None and goals.size else None
    ids = arrays.get("ids")
    ids = np.asarray(ids, dtype=int) if ids is not None and ids.size == points.shape[1] else np.arange(points.shape[1])
    errors = np.asarray(arrays.get("error", np.empty((0, 0))), dtype=float)
    images: dict[int, Path] = {}
    image_dir = run_dir / "images"
    if image_dir.is_dir():
        for entry in image_dir.iterdir():
            m = _STEP_PNG.match(entry.name)
            if m:
                images[int(m.group(1))] = entry
    size = _image_size(run_dir, images, points)
    try:
        for k in range(len(points)):
            background = None
            if k in images:
                img = cv2.imread(str(images[k]), cv2.IMREAD_COLOR)  # BGR, as the saver wrote it
                background = img if img is not None else None
            if background is None:
                background = _colour(None, size)
            e = errors[k] if k < len(errors) else np.empty(0)
            feature_error = float(np.linalg.norm(e)) if e.size and np.all(np.isfinite(e)) else float("nan")
            writer.write(draw_frame(background, points[: k + 1], ids, goals, k, feature_error))
        return writer.finish()
    except BaseException:
        writer.discard()
        raise

