"""A real camera: frames from ``cv2.VideoCapture`` of a device, a video file or a stream URL.

The same component replays a recorded video (``source`` a file), so what
was filmed once can be run through an extractor again, frame by frame, with
the frames' own timestamps. With no ``source`` it shows a still test pattern,
so that it builds and captures anywhere (set ``source`` to use a camera).

It holds the device from construction to :meth:`VideoCamera.close`, which
the pipeline calls on every exit path of a run.
"""

from __future__ import annotations

import math
import os
import time
import warnings

import cv2
import numpy as np
from pydantic import Field, field_validator, model_validator

from uvservo.config import ComponentConfig
from uvservo.errors import UvservoError
from uvservo.interfaces import Camera, Observation

__all__ = [
    "VideoCamera",
    "VideoCameraConfig",
    "CameraError",
    "EndOfVideoError",
    "TEST_PATTERN",
    "BACKENDS",
    "pattern_image",
]

#: the ``source`` of a still test pattern in place of a device
TEST_PATTERN = "test-pattern"

#: ``backend`` names: OpenCV's capture APIs (``cv2.CAP_<NAME>``) a user may ask for
BACKENDS = ("any", "V4L2", "FFMPEG", "GSTREAMER", "DSHOW", "MSMF", "AVFOUNDATION", "IMAGES")

_PATTERN_SIZE = (640, 480)
_PATTERN_FPS = 30.0


class CameraError(UvservoError, RuntimeError):
    """The camera cannot be opened or gives no frame; the message names the source.

    Raised from a run's capture, it ends the run as ``component_error`` with the robot stopped.
    """


class EndOfVideoError(CameraError):
    """A video file played to its end (``loop = false``): there is no next frame."""


class VideoCameraConfig(ComponentConfig):
    source: int | str = Field(
        TEST_PATTERN,
        description="what to open: a device index (0 is the first camera; a string of digits is one too), a video "
        "file's path (or an image sequence such as 'frames/%04d.png'), or a stream URL ('rtsp://...', "
        "'http://...'); 'test-pattern' (the default) a still synthetic image, for trying a pipeline without a camera",
    )
    image_width_px: int | None = Field(None, gt=0, description="frame width to ask the device for (it may give "
                                       "another: image_size is what it gives)")
    image_height_px: int | None = Field(None, gt=0, description="frame height to ask the device for")
    fps: float | None = Field(None, gt=0, description="frame rate to ask the device for, frames per second")
    flush_frames: int = Field(
        0,
        ge=0,
        description="frames grabbed and dropped before each capture, so that the image is taken after the last "
        "motion and not queued from before it (a device buffers a few frames); of a file, frames skipped",
    )
    buffer_size: int | None = Field(
        None,
        ge=1,
        description="frames the device may queue (CAP_PROP_BUFFERSIZE); 1 keeps frames fresh where the backend "
        "supports it (V4L2, DirectShow); a warning says when it does not, and flush_frames does the same anywhere",
    )
    loop: bool = Field(False, description="a video file starts again at its end (its timestamps keep increasing); "
                       "otherwise the capture after the last frame is an EndOfVideoError")
    color: bool = Field(False, description="RGB (H, W, 3) images; grey (H, W) ones otherwise")
    backend: str = Field("any", description=f"OpenCV's capture API: one of {', '.join(BACKENDS)}")

    @field_validator("source", mode="before")
    @classmethod
    def _path(cls, value):
        return os.fspath(value) if isinstance(value, os.PathLike) else value

    @field_validator("source")
    @classmethod
    def _source(cls, value):
        if isinstance(value, int):
            if value < 0:
                raise ValueError(f"a device index must be >= 0, got {value}")
            return value
        text = value.strip()
        if not text:
            raise ValueError("source must be a device index, a file path or a URL; got an empty string")
        return int(text) if text.isdigit() else value

    @field_validator("backend")
    @classmethod
    def _backend(cls, value: str):
        if value not in BACKENDS or (value != "any" and not hasattr(cv2, f"CAP_{value}")):
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {value!r}")
        return value

    @model_validator(mode="after")
    def _loop_needs_a_file(self):
        if self.loop and _kind(self.source) != "file":
            raise ValueError(f"loop = true replays a video file; the source {self.source!r} is a {_kind(self.source)}")
        return self


def _kind(source: int | str) -> str:
    """'device', 'stream', 'file' or 'test pattern'."""
    if isinstance(source, int):
        return "device"
    if source == TEST_PATTERN:
        return "test pattern"
    return "stream" if "://" in source else "file"


def _describe(source: int | str) -> str:
    kind = _kind(source)
    if kind == "device":
        return f"device {source}"
    return f"{kind} {source!r}" if kind != "test pattern" else "the test pattern"


def pattern_image(width: int, height: int) -> np.ndarray:
    """The still test pattern ``(height, width)`` uint8: grey ramps, and a line saying how to choose a camera."""
    x = np.linspace(40, 215, width)
    y = np.linspace(0, 1, height)[:, None]
    image = np.rint(x * (0.6 + 0.4 * y)).astype(np.uint8)
    cv2.putText(image, "uvservo video camera: set camera.source", (10, height // 2), cv2.FONT_HERSHEY_SIMPLEX,
                max(width / 1100, 0.3), 255, 1, cv2.LINE_AA)
    return image


class VideoCamera(Camera):
    """Frames of ``cv2.VideoCapture(source)``, one per :meth:`capture`, with a timestamp.

    ``timestamp_s`` is the frame's position in the file for a video file
    (increasing on across loops), ``time.monotonic()`` when the frame was
    grabbed for a device or a stream, and ``frame / fps`` (30 fps unless
    asked otherwise) for the test pattern. Size and frame rate are requests
    of a device: :attr:`image_size` is what it gives; a file's are its own.

    Raises
    ------
    CameraError
        The source cannot be opened (it names the source), or a capture gets no frame.
    EndOfVideoError
        A capture after a file's last frame, unless ``loop``.
    """

    Config = VideoCameraConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        self._kind = _kind(c.source)
        self._capture = None
        self._frames = 0  # frames captured
        self._offset_s = 0.0  # time of the loops already played
        self._last_s: float | None = None  # the last frame's position in the file
        self._period_s = 1.0 / (c.fps or _PATTERN_FPS)
        if self._kind == "test pattern":
            size = (c.image_width_px or _PATTERN_SIZE[0], c.image_height_px or _PATTERN_SIZE[1])
            self._pattern = pattern_image(*size)
            self._size = size
            return
        self._open()

    # ------------------------------------------------------------ device

    def _open(self) -> None:
        c = self.config
        where = _describe(c.source)
        if self._kind == "file" and "%" not in str(c.source) and not os.path.exists(c.source):
            raise CameraError(f"the video camera cannot open {where}: there is no such file")
        api = cv2.CAP_ANY if c.backend == "any" else getattr(cv2, f"CAP_{c.backend}")
        capture = cv2.VideoCapture(c.source, api)
        if not capture.isOpened():
            capture.release()
            why = {
                "device": "no such device, it is in use by another program, or the backend cannot drive it",
                "stream": "the stream cannot be reached or read",
                "file": "it is not a video OpenCV's backends can read",
            }[self._kind]
            raise CameraError(f"the video camera cannot open {where} (backend {c.backend}): {why}")
        self._capture = capture
        try:
            self._configure()
        except Exception:
            self.close()
            raise

    def _configure(self) -> None:
        c, cap = self.config, self._capture
        where = _describe(c.source)
        if self._kind == "file":
            given = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            file_fps = cap.get(cv2.CAP_PROP_FPS)
            requests = (("image_width_px", c.image_width_px), ("image_height_px", c.image_height_px))
            for (name, asked), got in zip(requests, given):
                if asked is not None and asked != got:
                    raise CameraError(
                        f"{where} has frames of {given[0]} x {given[1]} px; {name} = {asked} cannot be asked of a file "
                        "(leave it unset)"
                    )
            if c.fps is not None and not math.isclose(c.fps, file_fps, rel_tol=1e-3):
                raise CameraError(
                    f"{where} plays at {file_fps:g} fps; fps = {c.fps:g} cannot be asked of a file (leave it unset)"
                )
            if file_fps > 0:
                self._period_s = 1.0 / file_fps
        else:
            if c.image_width_px is not None:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, c.image_width_px)
            if c.image_height_px is not None:
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, c.image_height_px)
            if c.fps is not None:
                cap.set(cv2.CAP_PROP_FPS, c.fps)
            if c.buffer_size is not None and not cap.set(cv2.CAP_PROP_BUFFERSIZE, c.buffer_size):
                warnings.warn(
                    f"{where}: the {cap.getBackendName()} backend does not take CAP_PROP_BUFFERSIZE; use flush_frames "
                    "to drop queued frames instead",
                    stacklevel=3,
                )
            given = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if min(given) <= 0:  # some backends report no size until a frame is read
            ok, frame = cap.read()
            if not ok or frame is None:
                raise CameraError(f"the video camera opened {where} but could not read a frame from it")
            given = (frame.shape[1], frame.shape[0])
            if self._kind == "file":
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        asked = (c.image_width_px, c.image_height_px)
        if self._kind != "file" and any(a is not None and a != g for a, g in zip(asked, given)):
            warnings.warn(
                f"{where} gives frames of {given[0]} x {given[1]} px, not the {asked[0]} x {asked[1]} asked for",
                stacklevel=3,
            )
        self._size = given

    def close(self) -> None:
        """Release the device or file; safe to call more than once."""
        capture, self._capture = self._capture, None
        if capture is not None:
            capture.release()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - at interpreter exit the device may already be gone
            pass

    # ------------------------------------------------------------ camera

    @property
    def image_size(self) -> tuple[int, int]:
        return self._size

    def _grab(self) -> float:
        """Grab the next frame; its timestamp, seconds."""
        c, cap = self.config, self._capture
        if cap is None:
            raise CameraError(f"the video camera of {_describe(c.source)} is closed")
        if cap.grab():
            if self._kind == "file":
                return self._file_time(cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0)
            return time.monotonic()
        if self._kind != "file":
            raise CameraError(f"{_describe(c.source)} gave no frame (disconnected, or the stream ended)")
        if not c.loop:
            raise EndOfVideoError(f"{_describe(c.source)} ended after {self._frames} frames captured (loop = false)")
        # start again: the next loop's timestamps continue where this one ended
        self._offset_s += (self._last_s or 0.0) + self._period_s
        self._last_s = None
        cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
        if not cap.grab():
            raise CameraError(f"{_describe(c.source)} gave no frame after starting again from its beginning")
        return self._file_time(cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0)

    def _file_time(self, position_s: float) -> float:
        if self._last_s is not None and not position_s > self._last_s:
            position_s = self._last_s + self._period_s  # a backend that reports no position: one frame on
        self._last_s = position_s
        return self._offset_s + position_s

    def capture(self) -> Observation:
        c = self.config
        if self._kind == "test pattern":
            t = self._frames * self._period_s
            self._frames += 1
            image = self._pattern if not c.color else cv2.cvtColor(self._pattern, cv2.COLOR_GRAY2RGB)
            return Observation(image_size=self._size, image=image.copy(), timestamp_s=t)
        for _ in range(c.flush_frames):
            self._grab()
        t = self._grab()
        ok, frame = self._capture.retrieve()
        if not ok or frame is None:
            raise CameraError(f"{_describe(c.source)} grabbed a frame that could not be decoded")
        frame = np.asarray(frame)
        if frame.dtype != np.uint8:
            raise CameraError(f"{_describe(c.source)} gave {frame.dtype} frames; the video camera reads 8-bit ones")
        if frame.ndim == 2:
            image = cv2.cvtColor(frame, cv2.COLOR_GRAY2RGB) if c.color else frame
        else:
            code = (cv2.COLOR_BGR2RGB if frame.shape[2] == 3 else cv2.COLOR_BGRA2RGB) if c.color else (
                cv2.COLOR_BGR2GRAY if frame.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
            )
            image = cv2.cvtColor(frame, code)
        if (image.shape[1], image.shape[0]) != self._size:
            raise CameraError(
                f"{_describe(c.source)} gave a frame of {image.shape[1]} x {image.shape[0]} px, not the "
                f"{self._size[0]} x {self._size[1]} it reported when opened"
            )
        self._frames += 1
        return Observation(image_size=self._size, image=image, timestamp_s=float(t))
