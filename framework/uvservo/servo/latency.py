"""The camera's latency, measured at teaching from the motions the servo makes anyway, and the gain it allows.

A camera that stamps its frames (``Observation.timestamp_s``) has its
latency measured at teaching, with no motion or frame added:

- from the dithered views (``run.noise_dither_pairs``), when there are
  any (:func:`dither_latency`): one view is taken after each of the ``2K``
  small displacements ``q0 + d_1, q0 - d_1, ...``. With a latency of ``L``
  frames, a view stamped ``t`` shows the pose set by the last motion that
  came before the frame ``t - L T`` (``T`` the frame period; a motion comes
  after the frame used before it). For each ``L`` from 0 the views are
  given the poses they show, and the points are fitted as linear in the
  joints about the still view: the residuals are those of the image noise
  at the true latency, of the image motion between poses at any other. The
  smallest ``L`` whose median residual is within 10 % of the smallest (and
  1e-9 px) is the latency, up to 8 frames; with 0 the dithered views are
  used exactly as without timestamps, and otherwise paired as the latency
  says for the image noise they show.
- else at the first motion the servo makes on its own after the still
  frames (the first auxiliary view or exploratory motion at the goal).
  The last still frame before it is stamped ``t0``.
After the motion, fresh frames (new timestamps) are taken until one differs
from the still view by more than any still frame did: the median distance
of its points from the still view beyond :data:`RESPONSE_FACTOR` times the
largest such distance among the still frames (and beyond 1e-6 px). That
frame, stamped ``t_response``, is the first captured after the motion
ended, one frame period ``T`` after the last captured before it, so the
latency is ``(t_response - t0) / T - 1`` frames. With no latency the first
new frame responds and nothing more is captured than without timestamps. A
frame dropped just then makes the count one frame longer; one that the
motion moves too little to show leaves the latency unmeasured (taken as 0,
and said so).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

__all__ = [
    "LatencyProbe", "RESPONSE_FACTOR", "PROBE_FRAMES", "dither_latency", "dithered_noise", "latency_of", "latency_text",
    "spread_px", "stable_fraction",
]

#: a view has responded to a motion when its points are farther from the still view than this many times
#: the farthest still frame
RESPONSE_FACTOR = 4.0
#: a dithered point farther from the still view than this many times the typical image motion (plus a pixel)
#: is a wrong correspondence (as in uvservo.servo.noise.dither_noise)
_GATE = 10.0
#: fresh frames watched for the image to respond to the probed motion
PROBE_FRAMES = 60


@dataclass(frozen=True)
class LatencyProbe:
    """The latency measured at teaching.

    Attributes
    ----------
    latency_frames : int or None
        Frames between a capture and its delivery (None: the image did not respond within :data:`PROBE_FRAMES`).
    period_s : float or None
        The camera's frame period, s, from its timestamps.
    frames_watched : int
        Fresh frames taken after the probed motion until the image responded.
    """

    latency_frames: int | None
    period_s: float | None
    frames_watched: int = 0

    @property
    def latency_s(self) -> float | None:
        if self.latency_frames is None or self.period_s is None:
            return None
        return self.latency_frames * self.period_s

    def as_dict(self) -> dict:
        return {"latency_frames": self.latency_frames, "latency_s": self.latency_s, "frame_period_s": self.period_s}


def spread_px(view: np.ndarray, still: np.ndarray) -> float:
    """Median distance, px, of the points of ``view (N, 2)`` from ``still (N, 2)`` (inf when none is visible)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        d = np.linalg.norm(np.asarray(view, float) - still, axis=1)
        return float(np.nanmedian(d)) if np.isfinite(d).any() else math.inf


def _fit_residual(dq: np.ndarray, y: np.ndarray) -> tuple[float, int]:
    """Median absolute residual, px, of ``y (S, C) = a + dq (S, n) B`` fitted per column on its finite rows."""
    X = np.hstack([np.ones((len(dq), 1)), dq])
    rank = np.linalg.matrix_rank(X)
    residuals = []
    for column in y.T:
        rows = np.isfinite(column)
        if rows.sum() < rank + 2:
            continue
        coef, *_ = np.linalg.lstsq(X[rows], column[rows], rcond=None)
        residuals.append(np.abs(column[rows] - X[rows] @ coef))
    if not residuals:
        return math.inf, 0
    return float(np.median(np.concatenate(residuals))), len(residuals)


def dither_latency(d: np.ndarray, views: list[np.ndarray], stamps: list[float], before: list[float], period_s: float,
                   still: np.ndarray, max_latency: int = 8) -> tuple[int | None, dict[int, float], list]:
    """The latency, frames, that best pairs the dithered views with the poses they show (see the module).

    For each latency ``L`` the views are given the poses they show, and the
    image points are fitted as linear in the joints about the still view
    (with it); the residuals are the image noise at the true latency, the
    image motion between poses at any other.

    Parameters
    ----------
    d : (K, n) array, rad, the half-differences of each pair's joints
    views : 2K arrays (N, 2), px, the views taken after each motion, in order (``+d_1, -d_1, +d_2, ...``)
    stamps : 2K floats, s, their timestamps
    before : 2K floats, s, the timestamp of the last frame used before each motion
    period_s : the camera's frame period, s
    still : (N, 2) array, px, the still view the pairs are about

    Returns
    -------
    latency_frames : int or None (None: no latency could be judged)
    residual_by_latency : the median absolute residual, px, of every latency tried (inf: too few views)
    pairs : the pairs ``(k, plus (N, 2), minus (N, 2))`` of the views so given their poses
    """
    d = np.asarray(d, dtype=float)
    K, n = d.shape
    T = float(period_s)
    t_before = np.asarray(before, dtype=float)
    offsets = [d[k] * (1.0 if sign == 0 else -1.0) for k in range(K) for sign in (0, 1)]
    still = np.asarray(still, dtype=float)
    # a point far beyond the dither's typical image motion (over every view) is a wrong correspondence
    gated = np.array(views, dtype=float).reshape(len(views), *still.shape)
    dist = np.linalg.norm(gated - still, axis=2)
    typical = float(np.nanmedian(dist)) if np.isfinite(dist).any() else 0.0
    gated[dist > _GATE * typical + 1.0] = np.nan
    residual: dict[int, float] = {}
    paired: dict[int, list] = {}
    for L in range(0, max(0, min(max_latency, 2 * K - 1)) + 1):
        dq, y = [np.zeros(n)], [np.asarray(still, float).ravel()]
        plus, minus = [None] * K, [None] * K
        for view, fit_view, t in zip(views, gated, stamps):
            pose = int(np.sum(t_before + L * T < t - 0.5 * T))  # 0: the still pose; p: after motion p
            dq.append(np.zeros(n) if pose == 0 else offsets[pose - 1])
            y.append(fit_view.ravel())
            if pose:
                k, sign = (pose - 1) // 2, (pose - 1) % 2
                slot = plus if sign == 0 else minus
                if slot[k] is None:
                    slot[k] = view
        paired[L] = [(k, plus[k], minus[k]) for k in range(K) if plus[k] is not None and minus[k] is not None]
        dq_a = np.array(dq)
        if len(dq_a) < np.linalg.matrix_rank(dq_a) + 4:
            residual[L] = math.inf
            continue
        residual[L] = _fit_residual(dq_a, np.array(y))[0]
    finite = [v for v in residual.values() if math.isfinite(v)]
    if not finite:
        return None, residual, []
    best = min(finite)
    L = min(k for k, v in residual.items() if v <= 1.1 * best + 1e-9)
    return L, residual, paired[L]


def stable_fraction(latency_frames: int) -> float:
    """The largest fraction of the error a command may close per frame period under a delay of ``latency_frames``.

    For ``e[k+1] = e[k] - a e[k-L]`` (a proportional loop whose views are
    ``L`` frames old) the roots stay inside the unit circle for
    ``a < 2 sin(pi / (2 (2L + 1)))``; half of that keeps them well damped:
    1 at L = 0, 0.5 at 1, 0.31 at 2, 0.22 at 3, 0.17 at 4.
    """
    return math.sin(math.pi / (2.0 * (2 * int(latency_frames) + 1)))


def dithered_noise(explorer, sensing, pairs: int, step_rad: float, seed: int, still: np.ndarray) -> float:
    """The dithered views' image noise, px (:func:`~uvservo.servo.noise.dither_noise`), and the latency from them.

    The views are taken by ``explorer.dither`` through ``sensing``; when the
    camera stamps its frames the latency they show is measured
    (:func:`dither_latency`), set on ``sensing`` (the views after the dither's
    return wait for it) and kept in ``sensing.probe``, and the noise is that
    of the views paired with the poses they show. With a latency of 0, or
    without timestamps, exactly the noise of the views as taken.
    """
    from .noise import dither_noise

    stamps: list = []
    before: list = []

    def capture() -> np.ndarray:
        before.append(sensing.timestamp_s)  # the last frame used before the motion just made
        points = sensing.points()
        stamps.append(sensing.timestamp_s)
        return points

    d, plus, minus = explorer.dither(capture, pairs, step_rad, seed)
    if sensing.period_s is None or any(t is None for t in stamps + before):
        return dither_noise(d, plus, minus, still)
    views = [v for pair in zip(plus, minus) for v in pair]
    latency, _, paired = dither_latency(d, views, stamps, before, sensing.period_s, still)
    if latency is None:
        sensing.probe = LatencyProbe(None, sensing.period_s)
        return dither_noise(d, plus, minus, still)
    sensing.set_latency(latency)
    sensing.probe = LatencyProbe(latency, sensing.period_s, len(views))
    if latency == 0:
        return dither_noise(d, plus, minus, still)
    keep = [k for k, _, _ in paired]
    return dither_noise(d[keep], np.array([p for _, p, _ in paired]), np.array([m for _, _, m in paired]), still)


def latency_of(sensing) -> dict | None:
    """The latency as ``sensing`` measured it (:meth:`LatencyProbe.as_dict`); None: the camera gives no timestamps."""
    if sensing.probe is not None:
        return sensing.probe.as_dict()
    if sensing.timestamp_s is None:
        return None
    return LatencyProbe(None, sensing.period_s).as_dict()


def latency_text(latency: dict, look_then_move: bool) -> str:
    """What the loop does about the latency ``latency`` (:meth:`LatencyProbe.as_dict`), for the record's timing."""
    frames, period = latency.get("latency_frames"), latency.get("frame_period_s")
    if frames is None:
        return "camera latency not measured at teaching (no motion showed it); taken as 0; repeated frames skipped"
    ms = f" ({1e3 * frames * period:.0f} ms)" if period else ""
    what = ("every view taken after the last command ended" if look_then_move
            else "each view paired with the joints read when it was captured")
    return f"camera latency {frames} frames{ms} measured at teaching; repeated frames skipped; {what}"
