"""Pinhole projection."""

from __future__ import annotations

import numpy as np

from uvservo.math.transforms import invert_transform

__all__ = ["intrinsic_matrix", "project_points", "camera_matrix"]


def intrinsic_matrix(f: float, cx: float, cy: float) -> np.ndarray:
    """``K (3, 3)`` for focal length ``f`` and principal point ``(cx, cy)``, pixels."""
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def camera_matrix(K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """``P = K [R | t] (3, 4)`` mapping world points to pixels."""
    return K @ invert_transform(T_world_cam)[:3, :]


def project_points(K: np.ndarray, T_world_cam: np.ndarray, points_world: np.ndarray, min_depth: float = 1e-9) -> np.ndarray:
    """Pixels ``(N, 2)`` of ``points_world (N, 3)``; NaN for points with depth below ``min_depth``."""
    R = T_world_cam[:3, :3]
    # camera coordinates (p - t) R, then K
    X = (points_world - T_world_cam[:3, 3]) @ R
    h = X @ K.T
    z = X[:, 2]
    # the usual view, every point in front: the nearest decides it
    if z.size and not float(z.min()) >= min_depth:
        hidden = z < min_depth
        if hidden.any():
            z = np.where(hidden, np.nan, z)
    return h[:, :2] / z[:, None]
