"""The simulated cameras' clock and timing faults: frame rate, latency, dropped frames, a frozen camera (not a component).

A simulated camera that takes :class:`TimedCamera` as a base, before its
simulated-camera base, and whose config takes :class:`CameraTimingConfig`
as a base, gets:

- ``fps``: each :meth:`~TimedCamera.capture` is one frame of a simulated
  clock; frame ``n`` (counted from 0 since the last
  :meth:`~TimedCamera.reseed`) is stamped ``timestamp_s = n / fps``;
- ``latency_frames = L``: capture ``n`` returns the observation of frame
  ``n - L``, with its timestamp (the first ``L`` captures return frame 0);
- ``drop_fraction = p``: each frame after the first is lost with
  probability ``p``, and the capture returns the observation it returned
  before, with its old timestamp, as a camera whose frame did not arrive;
  the draws come from their own generator seeded by the camera's seed, so
  the pixel noise stays as it was;
- ``freeze_after_frames = F``: from capture ``F`` on, the camera repeats
  the observation it returned at capture ``F - 1``, timestamp included,
  for ever (a camera that stopped delivering frames; a watchdog's test).

The camera renders a frame at every capture, whatever is returned, so that
its noise streams and :attr:`~uvservo.sim.SimulatedCamera.last_pose` (the
true pose now, where the robot is, not where a late frame was taken from)
do not depend on the faults. With the defaults (30 Hz, no latency, no
drops, no freeze) a capture is the camera's own, stamped, with no extra
random draw: its points and image are bit-identical to the untimed camera's.
"""

from __future__ import annotations

import dataclasses
from collections import deque

import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.interfaces import Observation

__all__ = ["CameraTimingConfig", "TimedCamera"]

#: the drop draws' stream, beside the noise (``seed``) and the outliers (``[seed, 1]``) of ``_model``
_DROP_STREAM = 2


class CameraTimingConfig(ComponentConfig):
    """The timing of a simulated camera: its clock and its faults.

    Attributes
    ----------
    fps : float
        Frame rate of the simulated clock, Hz (frames per second): frame
        ``n`` is stamped ``n / fps`` seconds.
    latency_frames : int
        Frames, >= 0, between the capture of a frame and its delivery: a
        capture returns the frame taken ``latency_frames`` captures earlier.
    drop_fraction : float
        Probability, in [0, 1), that a frame is lost; the capture then
        returns the previous observation again with its old timestamp.
        Seeded by the camera's seed.
    freeze_after_frames : int or None
        After this many frames (>= 1) the camera repeats its last frame
        and timestamp for ever; None: it never freezes.
    """

    fps: float = Field(30.0, gt=0, le=1e6, description="frame rate of the simulated clock, Hz: frame n is stamped n / fps s")
    latency_frames: int = Field(
        0, ge=0, le=1000, description="frames between capture and delivery: a capture returns the frame taken that many captures earlier"
    )
    drop_fraction: float = Field(
        0.0, ge=0, lt=1, description="probability that a frame is lost (the previous observation is returned again, old timestamp); seeded"
    )
    freeze_after_frames: int | None = Field(
        None, ge=1, description="after this many frames the camera repeats its last frame and timestamp for ever; none: never"
    )


class TimedCamera:
    """Mixin giving a simulated camera the clock and timing faults of :class:`CameraTimingConfig`.

    Put it before the camera's base that implements ``capture()``
    (``class C(TimedCamera, PinholeModelCamera)``); it reads ``fps``,
    ``latency_frames``, ``drop_fraction`` and ``freeze_after_frames`` from
    ``self.config`` (the defaults where a config lacks one). :meth:`reseed`
    restarts the clock (frame 0, empty buffer) and seeds the drops, then
    calls the next ``reseed``.

    Attributes
    ----------
    frame_index : int
        Frames captured since the clock was restarted.
    delivered_frame : int or None
        The frame index of the observation the last capture returned.
    """

    frame_index: int = 0
    delivered_frame: int | None = None

    def reseed(self, seed: int | None = None) -> None:
        self.reset_timing(seed)
        super().reseed(seed)  # type: ignore[misc]

    def reset_timing(self, seed: int | None = None) -> None:
        """Restart the clock at frame 0, empty the latency buffer and seed the drops with ``seed``."""
        self.frame_index = 0
        self.delivered_frame = None
        self._frames: deque[tuple[int, Observation]] = deque()
        self._delivered: Observation | None = None
        self._drop_rng = np.random.default_rng(None if seed is None else [seed, _DROP_STREAM])

    def flush(self) -> None:
        """Forget the frames in the latency buffer (the robot was placed by hand and stood still longer than the
        latency): the next capture returns a fresh frame. The clock runs on."""
        if hasattr(self, "_frames"):
            self._frames.clear()

    def capture(self) -> Observation:
        """The observation this frame delivers (:class:`CameraTimingConfig` says which), stamped with its frame's time."""
        if not hasattr(self, "_frames"):
            self.reset_timing(0)
        c = self.config  # type: ignore[attr-defined]
        fps = float(getattr(c, "fps", 30.0))
        latency = int(getattr(c, "latency_frames", 0))
        p_drop = float(getattr(c, "drop_fraction", 0.0))
        freeze = getattr(c, "freeze_after_frames", None)
        n = self.frame_index
        fresh = super().capture()  # type: ignore[misc]
        self.frame_index = n + 1
        if freeze is not None and n >= freeze and self._delivered is not None:
            return self._delivered
        fresh = dataclasses.replace(fresh, timestamp_s=n / fps)
        if latency == 0:
            due, index = fresh, n
        else:
            self._frames.append((n, fresh))
            while len(self._frames) > latency + 1:
                self._frames.popleft()
            index, due = self._frames[0]
        # the first frame always arrives: there is nothing earlier to repeat
        if p_drop > 0.0 and self._delivered is not None and self._drop_rng.random() < p_drop:
            return self._delivered
        self._delivered, self.delivered_frame = due, index
        return due
