"""Image noise measured at teaching, robust averaging of still frames, and the settings that follow from the noise.

Nothing needs to be told the noise level: the servo takes ``run.noise_frames``
frames standing still at the start and measures it. Every setting left at its
default (``None``) in :class:`~uvservo.config.RunConfig` then follows from it.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from uvservo.config import RunConfig

__all__ = ["pixel_noise", "dither_noise", "feature_noise", "robust_mean", "Settings"]

_MAD_TO_STD = 1.4826
#: image noise of an averaged teaching view that the default number of teaching frames aims at, px
_GOAL_NOISE_PX = 0.035
#: spreads below this are floating-point rounding of the simulation, not image noise, px
_NUMERICAL_PX = 1e-6  # the standard deviation of a normal distribution per median absolute deviation
#: dithered views see the image motion's third-order terms (below 1e-4 px for millradian dithers); below
#: this they are not image noise, px
_DITHER_FLOOR_PX = 1e-3
#: a dithered point farther from the still view than this many times the dither's typical image motion
#: (plus a pixel) is a wrong correspondence
_DITHER_GATE = 10.0


def _mad_std(x: np.ndarray, axis: int = 0) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a point missing in every frame: NaN, as it should
        median = np.nanmedian(x, axis=axis)
        return _MAD_TO_STD * np.nanmedian(np.abs(x - np.expand_dims(median, axis)), axis=axis)


def pixel_noise(frames: list[np.ndarray] | np.ndarray) -> float:
    """Standard deviation of one coordinate of one point, px, from frames ``(K, N, 2)`` of a still view.

    Per coordinate, the sample standard deviation of the values within four
    MAD-based spreads of their median (so that a wrong correspondence in a
    frame does not count); the median over coordinates, corrected for the
    median of a chi distribution with ``K - 1`` degrees of freedom. 0 for
    fewer than two frames, and below 1e-6 px (rounding, not noise).
    """
    frames = np.asarray(frames, dtype=float)
    K = frames.shape[0]
    if K < 2 or not np.isfinite(frames).any():
        return 0.0
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(frames, axis=0)
        keep = np.abs(frames - median) <= 4.0 * _mad_std(frames) + 1e-12
        kept = np.where(keep, frames, np.nan)
        count = np.sum(keep, axis=0)
        std = np.sqrt(np.nansum((kept - np.nanmean(kept, axis=0)) ** 2, axis=0) / np.maximum(count - 1, 1))
    std = std[count >= 2]
    if std.size == 0:
        return 0.0
    noise = float(np.median(std) / math.sqrt(chi2.ppf(0.5, K - 1) / (K - 1)))
    return noise if noise > _NUMERICAL_PX else 0.0


def dither_noise(d: np.ndarray, plus: np.ndarray, minus: np.ndarray, centre: np.ndarray | None = None) -> float:
    """Standard deviation of one coordinate of one point, px, from views at opposite small displacements.

    Still frames show only the noise that changes from frame to frame. Errors
    that depend on the pose (pixel quantization of a rendered marker, the
    detector's bias on a given blob of pixels) are the same in every still
    frame, and show only when the robot moves. The differences of the views
    at ``q0 + d_k`` and ``q0 - d_k`` are ``2 J d_k`` plus twice the image
    error, with no second-order term; a least-squares fit of ``J`` per
    coordinate leaves residuals of the error alone.

    A point that lands farther from ``centre`` (the still view) than
    :data:`_DITHER_GATE` times the typical image motion of the dither is a
    wrong correspondence, and is left out of its coordinate's fit.

    Parameters
    ----------
    d : (K, n) array, rad, the half-differences of the joint positions of each pair
    plus, minus : (K, N, 2) arrays, px, the points of each pair's two views
    centre : (N, 2) array, px, the view the pairs are about (default: no gating)

    Returns
    -------
    float, px: the MAD-based spread of the residuals, corrected for the fitted
    degrees of freedom and for the difference of two views; 0 without two
    pairs more than the joints moved, or below 1e-3 px (higher-order terms, not noise).
    """
    d = np.asarray(d, dtype=float)
    plus, minus = np.array(plus, dtype=float), np.array(minus, dtype=float)
    if centre is not None:
        for views in (plus, minus):
            dist = np.linalg.norm(views - np.asarray(centre, dtype=float), axis=2)
            typical = float(np.nanmedian(dist)) if np.isfinite(dist).any() else 0.0
            views[dist > _DITHER_GATE * typical + 1.0] = np.nan
    D = (plus - minus).reshape(len(d), -1)
    A = 2.0 * d
    rank = np.linalg.matrix_rank(A) if A.size else 0
    scaled = []  # residuals, each divided by sqrt(1 - leverage): the noise's own spread
    for column in D.T:
        rows = np.isfinite(column)
        if rows.sum() < rank + 2:
            continue
        Ak, Dk = A[rows], column[rows]
        pinv = np.linalg.pinv(Ak)
        leverage = np.einsum("ij,ji->i", Ak, pinv)
        residual = Dk - Ak @ (pinv @ Dk)
        scaled.append(residual / np.sqrt(np.clip(1.0 - leverage, 1e-6, None)))
    if not scaled:
        return 0.0
    noise = _MAD_TO_STD * float(np.median(np.abs(np.concatenate(scaled)))) / math.sqrt(2.0)
    return noise if noise > _DITHER_FLOOR_PX else 0.0


def feature_noise(features: list[np.ndarray] | np.ndarray) -> np.ndarray:
    """Standard deviation of each feature ``(M,)`` from features ``(K, M)`` of still frames (MAD-based)."""
    features = np.asarray(features, dtype=float)
    if features.shape[0] < 2:
        return np.zeros(features.shape[1:])
    return _mad_std(features)


def robust_mean(frames: list[np.ndarray] | np.ndarray) -> np.ndarray:
    """The mean over frames ``(K, ...)`` of each value, leaving out those beyond 3 spreads of its median.

    A point of a frame that is a wrong correspondence does not move the mean;
    a value missing (NaN) in more than half of the frames is missing.
    """
    frames = np.asarray(frames, dtype=float)
    if frames.shape[0] == 1:
        return frames[0].copy()
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        median = np.nanmedian(frames, axis=0)
        spread = _mad_std(frames)
        keep = np.abs(frames - median) <= 3.0 * spread + 1e-9 * (1.0 + np.abs(median))
        out = np.where(keep, frames, 0.0).sum(axis=0) / np.maximum(keep.sum(axis=0), 1)
    out[np.isnan(frames).sum(axis=0) * 2 >= frames.shape[0]] = np.nan
    return out


@dataclass(frozen=True)
class Settings:
    """The loop's settings, resolved: what ``run`` says, and what the measured noise gives where it says nothing.

    Attributes
    ----------
    noise_px : image noise, px (standard deviation of one coordinate): of still frames, or of dithered views
        when these show more (errors that depend on the pose)
    frame_noise_px : the part of it that changes from frame to frame (averaging frames reduces only this), px
    tolerance_px, settle_steps : the convergence test
    exploration_step_rad, exploration_frames : the exploratory motions
    teach_frames : frames averaged for each teaching view
    """

    noise_px: float
    tolerance_px: float
    settle_steps: int
    exploration_step_rad: float
    exploration_frames: int
    teach_frames: int
    frame_noise_px: float = 0.0

    @classmethod
    def resolve(cls, run: RunConfig, noise_px: float, n_points: int, frame_noise_px: float | None = None) -> "Settings":
        """Fill the defaults of ``run`` from ``noise_px`` measured on ``n_points`` points.

        ``frame_noise_px`` (default: all of ``noise_px``) is the part that
        averaging frames taken standing still reduces; it alone sets the
        numbers of frames averaged.
        """
        frame = noise_px if frame_noise_px is None else min(frame_noise_px, noise_px)
        pose = math.sqrt(max(noise_px**2 - frame**2, 0.0))
        noisy = noise_px > 0.0
        settle = run.settle_steps or (10 if noisy else 1)
        # enough frames that the goal view's noise (frame / sqrt(frames)) stays near 0.035 px: with six points a
        # goal view off by 0.07 px moves the goal pose by millimetres along the weakest direction
        teach = run.teach_frames or (min(1000, max(10, math.ceil((frame / _GOAL_NOISE_PX) ** 2))) if frame > 0 else 1)
        if run.tolerance_px is not None:
            tolerance = run.tolerance_px
        elif noisy:
            tolerance = max(0.01, convergence_tolerance_px(frame, n_points, settle, teach, pose))
        else:
            tolerance = 0.01
        step = run.exploration_step_rad or (min(0.05, max(1e-3, 0.1 * noise_px)) if noisy else 1e-3)
        frames = run.exploration_frames or (10 if frame > 0 else 1)
        return cls(noise_px, tolerance, settle, step, frames, teach, frame)


def convergence_tolerance_px(
    noise_px: float, n_points: int, views: int, teach_frames: int, pose_noise_px: float = 0.0
) -> float:
    """Image tolerance that the mean of ``views`` views at the goal meets 19 times in 20, with a 25 % margin.

    At the goal each point of the averaged view is off its (``teach_frames``-
    averaged) goal by a 2-D normal of spread ``noise_px sqrt(1/views +
    1/teach_frames)``, and by ``pose_noise_px`` more for an error that depends
    on the pose (averaging still views does not reduce it); the largest of
    ``n_points`` such distances is below ``r`` with probability
    ``(1 - exp(-r^2 / 2 s^2))^n_points``.
    """
    s = math.sqrt(noise_px**2 * (1.0 / views + 1.0 / teach_frames) + pose_noise_px**2)
    per_point = 0.95 ** (1.0 / max(n_points, 1))
    return 1.25 * s * math.sqrt(-2.0 * math.log(1.0 - per_point))
