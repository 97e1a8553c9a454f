"""The image noise as teaching measures it, and what it makes of the taught features.

Teaching measures the image noise twice: in still frames (the camera's
noise) and in dithered views, views at opposite small displacements about
where the robot stands (the noise of an extractor whose error depends on the
pose, which still frames do not show). :func:`with_pose_noise` chooses the
one the loop's settings follow. :func:`taught_noise` turns the noise of the
start and goal views into the noise of the features: the standard deviation
of each feature of one frame, the whitening of the features (the loop's
coordinates under noise) and the goal as the loop will see it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uvservo.errors import DegenerateGeometryError, LostFeaturesError
from uvservo.interfaces import ProjectiveFeature

from .noise import Settings, feature_noise, robust_mean
from .whitening import FeatureWhitening

__all__ = ["TaughtNoise", "taught_noise", "with_pose_noise", "frame_features"]

#: views drawn per teaching view for the feature covariance when the image error depends on the pose
POSE_NOISE_DRAWS = 40
#: the random stream of those draws, apart from every other stream of the run's seed
POSE_NOISE_STREAM = 7
#: dithered views count as showing more noise than still frames when their estimate is this much larger
#: (about three standard errors of the estimate from ten pairs)
POSE_NOISE_RATIO = 1.3


def with_pose_noise(frame_noise_px: float, dither_noise_px: float) -> float:
    """The image noise, px: that of still frames, or of dithered views when these show clearly more."""
    return dither_noise_px if dither_noise_px > POSE_NOISE_RATIO * frame_noise_px else frame_noise_px


def frame_features(feature: ProjectiveFeature, initial: np.ndarray, frames, desired: np.ndarray) -> np.ndarray:
    """Features ``(K, M)`` of single still frames ``(N, 2)`` px, for their spread.

    A frame whose features cannot be computed (with wrong correspondences, a
    RANSAC draw can find too few points agreeing) is an outlier among them
    and is left out, as the robust averages leave out its points.
    """
    out = []
    for f in frames:
        try:
            out.append(feature.compute(initial, f, desired))
        except (DegenerateGeometryError, LostFeaturesError):
            continue
    return np.array(out)


@dataclass(frozen=True)
class TaughtNoise:
    """The feature noise taught at the start and the goal.

    ``noise (M,)``: the standard deviation of each feature of one frame, in
    the loop's coordinates; ``whitening``: the change of feature coordinates
    the loop works in (None: the features as computed); ``s_goal_frames
    (M,)``: the goal as single frames show it, in the features' own
    coordinates.
    """

    noise: np.ndarray
    whitening: FeatureWhitening | None
    s_goal_frames: np.ndarray


def taught_noise(
    feature: ProjectiveFeature,
    settings: Settings,
    start_points: np.ndarray,
    start_frames,
    points_desired: np.ndarray,
    desired_frames,
    s_desired: np.ndarray,
    seed: int,
    whiten: bool,
) -> TaughtNoise:
    """The feature noise from the start's and the goal's frames.

    Parameters
    ----------
    feature : ProjectiveFeature
        Started on the taught views.
    settings : Settings
        ``noise_px`` and ``frame_noise_px``, the image noise measured at the start.
    start_points, points_desired : (N, 2) array, px
        The initial and the desired view (robust means of their frames).
    start_frames, desired_frames : sequence of (N, 2) arrays, px
        The still frames those views were averaged from.
    s_desired : (M,) array
        The taught desired features.
    seed : int
        The run's seed; the draws standing in for views when the noise depends on the pose use their own stream.
    whiten : bool
        Whether the loop works in whitened features (``run.whiten_features``, an estimator that is not analytic).
    """
    if not settings.noise_px > 0:
        return TaughtNoise(np.zeros_like(s_desired), None, s_desired)
    if settings.noise_px > settings.frame_noise_px:
        # the error depends on the pose, and still frames do not show it: views drawn with the
        # measured noise about the teaching views stand in for them
        rng = np.random.default_rng([seed, POSE_NOISE_STREAM])
        draws = lambda p: [p + rng.normal(0.0, settings.noise_px, p.shape) for _ in range(POSE_NOISE_DRAWS)]  # noqa: E731
        start_frames, goal_frames = draws(start_points), draws(points_desired)
    else:
        goal_frames = desired_frames
    groups = [frame_features(feature, start_points, frames, points_desired) for frames in (start_frames, goal_frames)]
    groups = [g for g in groups if len(g) >= 2]
    centred = np.concatenate([g - robust_mean(g) for g in groups])
    whitening = FeatureWhitening.from_samples(centred) if whiten else None
    noise = feature_noise(centred if whitening is None else centred @ whitening.L.T)
    # the goal as the loop will see it: the mean of single-frame features at the goal, which
    # carries the same noise-induced bias as every feature of the loop (the features are not
    # linear in the points), so that the loop settles where the goal's frames were taken;
    # at the goal the views are those taught, less the noise of frames
    pose_only = settings.frame_noise_px == 0.0
    s_goal_frames = robust_mean(groups[-1]) if len(goal_frames) >= 2 and not pose_only else s_desired
    return TaughtNoise(noise, whitening, s_goal_frames)
