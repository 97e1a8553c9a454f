"""Sensing: camera, extractor, the point order fixed at teaching, and fresh frames.

A camera whose observations carry timestamps is judged by them:

- a frame whose timestamp repeats the last one used (a dropped frame, a
  camera polled faster than its rate) is never used again: the next
  capture is taken instead;
- after a motion (:meth:`Sensing.moved`), a frame is used only when it was
  captured after the motion ended. With a latency of ``L`` frames the first
  new frames after a motion were captured before it ended; the first frame
  used has a timestamp at least ``L - 1/2`` frame periods after the first
  new timestamp seen after the motion;
- waiting is bounded: no usable frame within ``run.watchdog_s`` seconds of
  frames ends the run as ``stale_frames``; without a watchdog, after 2 s
  of frames the frame at hand is used as it is (a frozen camera is then
  not noticed, as ``run.watchdog_s = "none"`` says).

Frames without a timestamp cannot be judged: each capture is used as it
comes, exactly as before timestamps existed.
"""

from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from uvservo.errors import StaleFramesError
from uvservo.interfaces import Camera, FeatureExtractor, ImagePoints, Observation

from .latency import PROBE_FRAMES, RESPONSE_FACTOR, LatencyProbe, spread_px
from .limits import Watchdog
from .noise import robust_mean

__all__ = ["Sensing", "JointHistory", "MAX_WAIT_S"]

#: the longest wait for a fresh frame without a watchdog, s (in frames at the measured period, or wall clock)
MAX_WAIT_S = 2.0
#: until the frame period is measured, waits are counted as if frames came at up to this rate, Hz
_FALLBACK_RATE_HZ = 1000.0


class JointHistory:
    """The last joint readings ``(time_s, q (n,))``, for the joints at an observation's capture time.

    ``time_s`` is the camera's time when ``q`` was read: the timestamp of the
    frame captured then plus the camera's latency.
    """

    def __init__(self, length: int = 256):
        self._items: deque[tuple[float, np.ndarray]] = deque(maxlen=length)

    def clear(self) -> None:
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)

    def add(self, time_s: float, q: np.ndarray) -> None:
        self._items.append((float(time_s), np.array(q, dtype=float)))

    def at(self, time_s: float, tolerance_s: float = 0.0) -> np.ndarray | None:
        """The last reading taken at or before ``time_s + tolerance_s``; the earliest when all are later; None
        when there is none."""
        if not self._items:
            return None
        chosen = self._items[0][1]
        for t, q in self._items:
            if t > time_s + tolerance_s:
                break
            chosen = q
        return chosen.copy()


class Sensing:
    """Image points ``(N, 2)`` of the camera's current view, in a fixed id order, from fresh frames.

    The order is that of the first view extracted after :meth:`reset` (the
    initial view at teaching); later views are aligned to it, NaN rows where
    a point is missing.

    Attributes
    ----------
    latency_frames : int
        The camera's latency, frames, as measured at teaching (0 until then).
    period_s : float or None
        The camera's frame period, s: the shortest positive difference of the
        timestamps of two consecutive captures (None: not seen).
    history : JointHistory
        Joint readings stamped by :meth:`note_joints`.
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
        self.latency_frames = 0
        self.period_s: float | None = None
        self.history = JointHistory()
        #: captures not used: their timestamp repeated the last one, or they were captured before a motion ended
        self.skipped = 0
        #: frames used although stale, after the longest wait, for want of a watchdog
        self.stale_used = 0
        self._last_ts: float | None = None  # the timestamp of the last frame used
        self._prev_capture_ts: float | None = None
        self._moved = False
        self._probe_armed = False
        #: the still view and response threshold of the latency's measurement, while it waits for a motion
        self._probe_still: tuple[np.ndarray, float] | None = None
        #: the latency measured (None: not yet, or the camera gives no timestamps)
        self.probe: LatencyProbe | None = None

    def start_probe(self, frames: list[np.ndarray]) -> None:
        """Measure the latency at the next motion (:mod:`uvservo.servo.latency`), from ``frames`` taken standing
        still; nothing when the camera gives no timestamps."""
        self.probe = None
        self.latency_frames = 0
        if self._last_ts is None or not frames:
            self._probe_still = None
            return
        still = robust_mean(frames)
        threshold = max(RESPONSE_FACTOR * max(spread_px(f, still) for f in frames), 1e-6)
        self._probe_still = (still, threshold)

    def set_latency(self, latency_frames: int | None) -> None:
        """Take the latency as measured elsewhere (a teaching recorded earlier): no measurement here."""
        self._probe_still = None
        self.latency_frames = int(latency_frames or 0)

    @property
    def max_wait_s(self) -> float:
        """The longest wait for a fresh frame, s: ``run.watchdog_s``, or :data:`MAX_WAIT_S` without a watchdog."""
        if self.watchdog is not None and self.watchdog.limit_s is not None:
            return float(self.watchdog.limit_s)
        return MAX_WAIT_S

    @property
    def latency_s(self) -> float:
        """The measured latency, s (0 while the period or the latency is unknown)."""
        return self.latency_frames * self.period_s if self.period_s else 0.0

    @property
    def timestamp_s(self) -> float | None:
        """The timestamp of the last frame used (None: the camera gives none, or nothing was captured)."""
        return self._last_ts

    def reset(self) -> None:
        """Start a run: forget the point order and the extractor's state."""
        self.ids = None
        self.extractor.reset()
        self._last_ts = self._prev_capture_ts = None
        self._moved = False
        self.history.clear()

    @property
    def probe_pending(self) -> bool:
        """Whether the latency is still to be measured at the servo's next motion."""
        return self._probe_still is not None

    def moved(self, by_hand: bool = False) -> None:
        """The robot has just moved: the next frame used is one captured after the motion ended.

        ``by_hand``: it was brought where it stands (a person, a simulator's
        placement), for an unknown time: not a motion to measure the latency by.
        """
        if self._last_ts is not None:
            self._moved = True
            self._probe_armed = not by_hand

    def note_joints(self, q: np.ndarray) -> None:
        """Stamp ``q (n,)`` rad, read with the last capture, with the camera's time of that capture."""
        if self._last_ts is not None:
            self.history.add(self._last_ts + self.latency_s, q)

    def joints_at_capture(self, q: np.ndarray) -> np.ndarray:
        """The joints ``(n,)`` rad when the last frame used was captured: ``q`` without latency or timestamps."""
        if self.latency_frames == 0 or self._last_ts is None or self.period_s is None:
            return q
        q_then = self.history.at(self._last_ts, 0.5 * self.period_s)
        return q if q_then is None else q_then

    def _capture(self) -> Observation:
        observation = self.camera.capture()
        ts = observation.timestamp_s
        if self.watchdog is not None:
            self.watchdog.observe(ts)
        if ts is not None and self._prev_capture_ts is not None:
            dt = ts - self._prev_capture_ts
            if dt > 0 and (self.period_s is None or dt < self.period_s):
                self.period_s = dt
        self._prev_capture_ts = ts
        return observation

    def _fresh(self) -> Observation:
        """The next observation to use: a new timestamp, captured after the last motion (see the module)."""
        observation = self._capture()
        ts = observation.timestamp_s
        last = self._last_ts
        if ts is None or last is None or not math.isfinite(ts):
            self._last_ts = ts if ts is not None and math.isfinite(ts) else None
            self._moved = False
            return observation
        first_new: float | None = None
        waited, started = 0, time.monotonic()
        while True:
            if ts is None or not math.isfinite(ts) or ts < last:
                break  # no timestamp, or the camera's clock restarted: nothing to judge it by
            if ts > last:
                if not self._moved or self.latency_frames == 0 or self.period_s is None:
                    break
                if first_new is None:
                    first_new = ts
                if ts >= first_new + (self.latency_frames - 0.5) * self.period_s:
                    break
            waited += 1
            self.skipped += 1
            frames_s = waited * (self.period_s or 1.0 / _FALLBACK_RATE_HZ)
            limit = self.max_wait_s
            if max(frames_s, time.monotonic() - started) > limit:
                if self.watchdog is None or self.watchdog.limit_s is None:
                    self.stale_used += 1
                    break  # no watchdog asked for: the frame is used as it is, as a camera without timestamps
                where = "run.watchdog_s = "
                raise StaleFramesError(
                    f"no fresh frame in {waited} captures ({frames_s:.3g} s of frames"
                    f"{'' if self.period_s else ' counted at up to ' + format(_FALLBACK_RATE_HZ, 'g') + ' Hz'}): "
                    f"the camera repeated timestamp {ts!r} or gave frames captured before the robot's last motion "
                    f"ended (latency {self.latency_frames} frames); {where}{limit:g} s"
                )
            observation = self._capture()
            ts = observation.timestamp_s
        self._last_ts = ts if ts is not None and math.isfinite(ts) else None
        self._moved = False
        return observation

    def points(self) -> np.ndarray:
        """Points of one fresh capture, aligned to :attr:`ids`."""
        if self._probe_still is not None and self._moved:
            return self._probe_points() if self._probe_armed else self._changed_points()
        return self._extracted(self._fresh())

    def _probe_points(self) -> np.ndarray:
        """The first view after the probed motion: fresh frames until the image responds; sets the latency."""
        still, threshold = self._probe_still
        self._probe_still = None
        t0 = self._last_ts
        self._moved = False  # every new frame is watched, those captured before the motion ended too
        for watched in range(1, PROBE_FRAMES + 1):
            xy = self._extracted(self._fresh())
            if spread_px(xy, still) > threshold:
                period, ts = self.period_s, self._last_ts
                if period and ts is not None and t0 is not None:
                    self.latency_frames = max(0, int(round((ts - t0) / period)) - 1)
                    self.probe = LatencyProbe(self.latency_frames, period, watched)
                return xy
        self.probe = LatencyProbe(None, self.period_s, PROBE_FRAMES)
        return xy

    def _changed_points(self) -> np.ndarray:
        """The first view after the robot was brought elsewhere by hand while the latency is still unknown: fresh
        frames until the view differs from the still one (the frames before were captured before it was moved)."""
        still, threshold = self._probe_still
        self._moved = False
        for _ in range(PROBE_FRAMES):
            xy = self._extracted(self._fresh())
            if spread_px(xy, still) > threshold:
                break
        return xy

    def _extracted(self, observation: Observation) -> np.ndarray:
        self.last_observation = observation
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
        """``count`` captures taken standing still (each a new frame when the camera gives timestamps)."""
        return [self.points() for _ in range(count)]

    def still_points(self, frames: int) -> np.ndarray:
        """Points of ``frames`` captures taken standing still, robustly averaged."""
        if frames == 1:
            return self.points()
        return robust_mean(self.frames(frames))
