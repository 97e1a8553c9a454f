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

__all__ = ["pixel_noise", "feature_noise", "robust_mean", "Settings"]

_MAD_TO_STD = 1.4826
#: image noise of an averaged teaching view that the default number of teaching frames aims at, px
_GOAL_NOISE_PX = 0.07
#: spreads below this are floating-point rounding of the simulation, not image noise, px
_NUMERICAL_PX = 1e-6  # the standard deviation of a normal distribution per median absolute deviation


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
    noise_px : image noise, px (standard deviation of one coordinate)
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

    @classmethod
    def resolve(cls, run: RunConfig, noise_px: float, n_points: int) -> "Settings":
        """Fill the defaults of ``run`` from ``noise_px`` measured on ``n_points`` points."""
        noisy = noise_px > 0.0
        settle = run.settle_steps or (10 if noisy else 1)
        # enough frames that the goal view's noise (noise_px / sqrt(frames)) stays near 0.07 px
        teach = run.teach_frames or (min(200, max(10, math.ceil((noise_px / _GOAL_NOISE_PX) ** 2))) if noisy else 1)
        if run.tolerance_px is not None:
            tolerance = run.tolerance_px
        elif noisy:
            tolerance = max(0.01, convergence_tolerance_px(noise_px, n_points, settle, teach))
        else:
            tolerance = 0.01
        step = run.exploration_step_rad or (min(0.05, max(1e-3, 0.1 * noise_px)) if noisy else 1e-3)
        frames = run.exploration_frames or (10 if noisy else 1)
        return cls(noise_px, tolerance, settle, step, frames, teach)


def convergence_tolerance_px(noise_px: float, n_points: int, views: int, teach_frames: int) -> float:
    """Image tolerance that the mean of ``views`` views at the goal meets 19 times in 20, with a 25 % margin.

    At the goal each point of the averaged view is off its (``teach_frames``-
    averaged) goal by a 2-D normal of spread ``noise_px sqrt(1/views +
    1/teach_frames)``; the largest of ``n_points`` such distances is below
    ``r`` with probability ``(1 - exp(-r^2 / 2 s^2))^n_points``.
    """
    s = noise_px * math.sqrt(1.0 / views + 1.0 / teach_frames)
    per_point = 0.95 ** (1.0 / max(n_points, 1))
    return 1.25 * s * math.sqrt(-2.0 * math.log(1.0 - per_point))
