"""Scenario geometry: the target and the desired camera pose.

Everything here is expressed in the *initial camera frame* (x right, y down,
z along the optical axis toward the target), as in the paper's Fig. 1.
"""

from __future__ import annotations

import numpy as np

from uvservo.math.transforms import euler_xyz_deg, make_transform

__all__ = ["DEFAULT_TARGET_POINTS_M", "desired_camera_transform", "target_points"]

#: A non-coplanar 6-point target about 1 m ahead of the initial camera, (6, 3) metres.
#: No three points are collinear and no four coplanar in the views of the paper's motions.
DEFAULT_TARGET_POINTS_M = np.array(
    [
        [-0.15, -0.10, 1.00],
        [0.12, -0.14, 0.95],
        [0.16, 0.10, 1.10],
        [-0.10, 0.15, 1.05],
        [0.02, -0.02, 0.85],
        [0.05, 0.08, 1.20],
    ]
)


def target_points(points_m=None) -> np.ndarray:
    """Target points ``(N, 3)`` in the initial camera frame (the default set if None)."""
    if points_m is None:
        return DEFAULT_TARGET_POINTS_M.copy()
    return np.asarray(points_m, dtype=float)


def desired_camera_transform(rotation_deg, translation_m, pivot: str, points_cam0: np.ndarray) -> np.ndarray:
    """``T_cam0_camd (4, 4)``: the desired camera pose in the initial camera frame.

    Parameters
    ----------
    rotation_deg : (3,) scipy ``'xyz'`` Euler angles, degrees
    translation_m : (3,) translation in the initial camera frame, metres
    pivot : ``"camera"`` rotates about the camera centre, ``"target"`` about
        the centroid of ``points_cam0``; the translation is applied after.
    points_cam0 : (N, 3) target points in the initial camera frame
    """
    R = euler_xyz_deg(rotation_deg)
    t = np.asarray(translation_m, dtype=float)
    if pivot == "target":
        c = points_cam0.mean(axis=0)
        t = c - R @ c + t
    elif pivot != "camera":
        raise ValueError(f"pivot must be 'camera' or 'target', got {pivot!r}")
    return make_transform(R, t)
