"""Random servo goals: roll about the optical axis, a tilt, a translation.

A goal is a desired camera pose in the initial camera frame (x right, y down,
z along the optical axis toward the target), as in :mod:`uvservo.math.scenario`.
Its rotation is ``R = R_tilt @ R_roll``:

* ``R_roll``: a rotation about the optical axis by ``roll`` drawn uniformly in
  ``[-max_roll_deg, max_roll_deg]`` (with ``min_roll_deg > 0``: ``|roll|``
  uniform in ``[min_roll_deg, max_roll_deg]``, either sign equally likely);
* ``R_tilt``: a rotation by ``tilt`` about a unit axis in the image plane,
  ``(cos a, sin a, 0)`` with ``a`` uniform in ``[0, 360)`` degrees. The goal's
  optical axis then makes exactly the angle ``tilt`` with the initial one.
  ``tilt`` is drawn so that the goal's optical axis is uniform over the cone
  of half-angle ``max_tilt_deg`` (``cos(tilt)`` uniform), which favours large
  tilts over a uniform draw of the angle itself; with ``min_tilt_deg > 0``
  over the band of the cone between the two half-angles.

The rotation is about ``pivot`` (the camera centre or the target centroid),
then the translation, drawn uniformly in the box ``translation_box_m``
(metres, initial camera frame), is added.

A candidate is rejected, and another drawn, unless at the goal every target
point lies in front of the camera at a depth of at least ``min_depth_m`` and
projects into a ``image_size_px`` image with focal length ``focal_length_px``
(principal point at the centre) at least ``margin_px`` from every border.
Reachability by a robot is *not* checked here: a run reports ``unreachable``.

The sampler is deterministic given ``seed``: candidates are drawn one after
another from ``numpy.random.default_rng(seed)``, five numbers each whatever
the ranges, so the lower bounds at 0 (their defaults) give exactly the goals
drawn without them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.scenario import desired_camera_transform, target_points

__all__ = [
    "DEFAULT_TRANSLATION_BOX_M",
    "GoalSamples",
    "goal_in_view",
    "sample_goals",
]

#: ``(3, 2)`` lower/upper bound of the goal translation per axis, metres:
#: x, y within +-0.15 m, z from 0.2 m back to 0.45 m toward the target.
DEFAULT_TRANSLATION_BOX_M = np.array([[-0.15, 0.15], [-0.15, 0.15], [-0.20, 0.45]])


@dataclass(frozen=True)
class GoalSamples:
    """``n`` accepted goals as arrays (one row per goal).

    Attributes
    ----------
    rotation_deg : (n, 3) scipy ``'xyz'`` Euler angles of ``R``, degrees
    translation_m : (n, 3) translation in the initial camera frame, metres
    roll_deg : (n,) rotation about the optical axis, degrees
    tilt_deg : (n,) angle between the goal and initial optical axes, degrees
    tilt_axis_deg : (n,) direction ``a`` of the tilt axis in the image plane, degrees
    pivot : ``"camera"`` or ``"target"``
    attempts : candidates drawn to accept the ``n`` goals
    """

    rotation_deg: np.ndarray
    translation_m: np.ndarray
    roll_deg: np.ndarray
    tilt_deg: np.ndarray
    tilt_axis_deg: np.ndarray
    pivot: str
    attempts: int

    def __len__(self) -> int:
        return int(self.rotation_deg.shape[0])


def goal_in_view(
    T_cam0_camd: np.ndarray,
    points_cam0: np.ndarray,
    focal_length_px: float = 800.0,
    image_size_px: tuple[int, int] = (1000, 1000),
    margin_px: float = 50.0,
    min_depth_m: float = 0.35,
) -> bool:
    """Whether every point is at least ``min_depth_m`` ahead and ``margin_px`` inside the image.

    Parameters
    ----------
    T_cam0_camd : (4, 4) the goal camera pose in the initial camera frame
    points_cam0 : (N, 3) target points in the initial camera frame, metres
    focal_length_px : focal length, pixels
    image_size_px : (width, height), pixels; the principal point is the centre
    margin_px : required distance of every point from every border, pixels
    min_depth_m : required depth of every point, metres
    """
    w, h = image_size_px
    K = intrinsic_matrix(focal_length_px, w / 2.0, h / 2.0)
    R, t = T_cam0_camd[:3, :3], T_cam0_camd[:3, 3]
    depth = (points_cam0 - t) @ R[:, 2]
    if np.any(depth < min_depth_m):
        return False
    uv = project_points(K, T_cam0_camd, points_cam0)
    inside = (uv[:, 0] >= margin_px) & (uv[:, 0] <= w - margin_px) & (uv[:, 1] >= margin_px) & (uv[:, 1] <= h - margin_px)
    return bool(np.all(inside))


def sample_goals(
    n: int,
    seed: int,
    max_roll_deg: float = 180.0,
    max_tilt_deg: float = 20.0,
    translation_box_m=DEFAULT_TRANSLATION_BOX_M,
    pivot: str = "camera",
    points_m=None,
    focal_length_px: float = 800.0,
    image_size_px: tuple[int, int] = (1000, 1000),
    margin_px: float = 50.0,
    min_depth_m: float = 0.35,
    max_attempts: int | None = None,
    min_roll_deg: float = 0.0,
    min_tilt_deg: float = 0.0,
) -> GoalSamples:
    """Draw ``n`` goals whose target view is fully inside the image (see the module doc).

    Parameters
    ----------
    n : number of goals
    seed : seed of ``numpy.random.default_rng``
    max_roll_deg : roll is uniform in ``[-max_roll_deg, max_roll_deg]``, degrees
    max_tilt_deg : largest angle between goal and initial optical axes, degrees
    translation_box_m : (3, 2) per-axis ``[low, high]`` of the translation, metres
    pivot : ``"camera"`` or ``"target"`` (the target centroid), as in ``ScenarioConfig``
    points_m : (N, 3) target points in the initial camera frame; default
        ``DEFAULT_TARGET_POINTS_M``
    focal_length_px, image_size_px, margin_px, min_depth_m : the view test of
        :func:`goal_in_view`
    max_attempts : give up after this many candidates (default ``1000 * n + 1000``)
    min_roll_deg : smallest ``|roll|``, degrees, in ``[0, max_roll_deg]``; ``|roll|`` is
        then uniform in ``[min_roll_deg, max_roll_deg]``, its sign either way
    min_tilt_deg : smallest tilt, degrees, in ``[0, max_tilt_deg]``

    Raises
    ------
    ValueError
        On out-of-range parameters, or when ``max_attempts`` candidates did
        not yield ``n`` goals.
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if not 0.0 <= max_roll_deg <= 180.0:
        raise ValueError(f"max_roll_deg must be in [0, 180], got {max_roll_deg}")
    if not 0.0 <= max_tilt_deg < 90.0:
        raise ValueError(f"max_tilt_deg must be in [0, 90), got {max_tilt_deg}")
    if not 0.0 <= min_roll_deg <= max_roll_deg:
        raise ValueError(f"min_roll_deg must be in [0, max_roll_deg = {max_roll_deg}], got {min_roll_deg}")
    if not 0.0 <= min_tilt_deg <= max_tilt_deg:
        raise ValueError(f"min_tilt_deg must be in [0, max_tilt_deg = {max_tilt_deg}], got {min_tilt_deg}")
    box = np.asarray(translation_box_m, dtype=float)
    if box.shape != (3, 2) or np.any(box[:, 0] > box[:, 1]):
        raise ValueError(f"translation_box_m must be (3, 2) rows of [low, high], got {box.tolist()}")
    if pivot not in ("camera", "target"):
        raise ValueError(f"pivot must be 'camera' or 'target', got {pivot!r}")
    points = target_points(points_m)
    max_attempts = 1000 * n + 1000 if max_attempts is None else max_attempts

    rng = np.random.default_rng(seed)
    cos_max = np.cos(np.radians(max_tilt_deg))
    cos_min = np.cos(np.radians(min_tilt_deg))  # exactly 1.0 at the default 0
    roll_span = max_roll_deg - min_roll_deg
    rows: list[tuple] = []
    attempts = 0
    while len(rows) < n:
        if attempts >= max_attempts:
            raise ValueError(
                f"only {len(rows)} of {n} goals had the target in view after {attempts} candidates; "
                "widen the image margin or shrink the ranges"
            )
        attempts += 1
        # one draw for the roll whatever the range: at min_roll_deg = 0 this is uniform(-max, max) exactly
        x = rng.uniform(-roll_span, roll_span)
        roll = x + np.copysign(min_roll_deg, x)
        tilt = np.degrees(np.arccos(rng.uniform(cos_max, cos_min)))
        axis_angle = rng.uniform(0.0, 360.0)
        t = rng.uniform(box[:, 0], box[:, 1])
        a = np.radians(axis_angle)
        R_tilt = Rotation.from_rotvec(np.radians(tilt) * np.array([np.cos(a), np.sin(a), 0.0]))
        R = R_tilt * Rotation.from_euler("z", roll, degrees=True)
        euler = R.as_euler("xyz", degrees=True)
        # built exactly as the harness will build it, from the Euler angles
        T = desired_camera_transform(euler, t, pivot, points)
        if goal_in_view(T, points, focal_length_px, image_size_px, margin_px, min_depth_m):
            rows.append((euler, t, roll, tilt, axis_angle))

    def col(i, shape):
        return np.array([r[i] for r in rows], dtype=float).reshape(shape)

    return GoalSamples(
        rotation_deg=col(0, (n, 3)),
        translation_m=col(1, (n, 3)),
        roll_deg=col(2, (n,)),
        tilt_deg=col(3, (n,)),
        tilt_axis_deg=col(4, (n,)),
        pivot=pivot,
        attempts=attempts,
    )


def __getattr__(name: str):
    # Transitional: random_goals builds ScenarioConfigs, so it lives in the config layer
    # (uvservo.config.random_goals); this lookup is kept only until its last caller imports it from there.
    if name == "random_goals":
        from uvservo.config.goals import random_goals

        return random_goals
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
