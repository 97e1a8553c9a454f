"""Rigid transforms as ``(4, 4)`` homogeneous matrices."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "make_transform",
    "invert_transform",
    "transform_points",
    "rotation_angle_deg",
    "pose_error",
    "euler_xyz_deg",
]


def make_transform(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """``(4, 4)`` transform from rotation ``R (3, 3)`` and translation ``t (3,)``."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def euler_xyz_deg(angles_deg) -> np.ndarray:
    """Rotation ``(3, 3)`` from scipy ``'xyz'`` Euler angles in degrees."""
    return Rotation.from_euler("xyz", np.asarray(angles_deg, dtype=float), degrees=True).as_matrix()


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform ``(4, 4)``."""
    R = T[:3, :3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T (4, 4)`` to ``points (N, 3)``."""
    return points @ T[:3, :3].T + T[:3, 3]


def rotation_angle_deg(R: np.ndarray) -> float:
    """Angle of rotation ``R (3, 3)`` in degrees, in [0, 180]."""
    c = (np.trace(R) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Position error (m) and rotation error (deg) between two poses ``(4, 4)``."""
    dp = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    return dp, rotation_angle_deg(T_a[:3, :3].T @ T_b[:3, :3])
