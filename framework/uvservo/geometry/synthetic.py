"""Synthetic scenes and camera paths of the reference paper's experiments.

Used by the geometry tests, benchmarks and docs; handy for servo tests too.
Frames: the world frame is the initial camera frame (x right, y down, z along
the optical axis), metres. Poses are ``(R_world_cam, C_world)``: the camera's
orientation and centre in the world.

Experiments (desired pose in the initial camera frame, rotations scipy
``'xyz'`` Euler angles in degrees):

====  =========================================  ======================
name  desired pose                               path
====  =========================================  ======================
B     translation (0.054, 0.054, -0.054) m       straight line
C     0.179 m along +z (toward the target)       straight line
D     rotation (-35.2, -14.5, -12.8) deg, then   orbit about the target
      translation (0.086, 0.086, -0.086) m       centroid, then translate
E     85 deg about z, 0.25 m along z             slerp + straight line
F     170 deg about z, 0.5 m along z             slerp + straight line
====  =========================================  ======================

Along a path, ``s = 0`` is the initial pose and ``s = 1`` the desired one;
rotation is slerped and translation interpolated linearly in ``s``.
"""

from __future__ import annotations

import numpy as np

from uvservo.math.projection import intrinsic_matrix
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from scipy.spatial.transform import Rotation, Slerp

from uvservo.errors import DegenerateGeometryError

__all__ = [
    "PAPER_K",
    "PAPER_POINTS",
    "EXPERIMENTS",
    "pinhole_camera",
    "project",
    "path_pose",
    "path_cameras",
]

#: Pinhole intrinsics: f = 800 px, principal point (500, 500), 1000 x 1000 image.
PAPER_K = intrinsic_matrix(800.0, 500.0, 500.0)

#: Six non-coplanar scene points (6, 3), metres, in the initial camera frame:
#: the servo scenarios' default target.
PAPER_POINTS = DEFAULT_TARGET_POINTS_M

#: Desired pose per experiment: (Euler 'xyz' deg, translation m, pivot about centroid).
EXPERIMENTS = {
    "B": ((0.0, 0.0, 0.0), (0.054, 0.054, -0.054), False),
    "C": ((0.0, 0.0, 0.0), (0.0, 0.0, 0.179), False),
    "D": ((-35.2, -14.5, -12.8), (0.086, 0.086, -0.086), True),
    "E": ((0.0, 0.0, 85.0), (0.0, 0.0, 0.25), False),
    "F": ((0.0, 0.0, 170.0), (0.0, 0.0, 0.5), False),
}


def pinhole_camera(R_world_cam, C_world, K=PAPER_K) -> np.ndarray:
    """Camera matrix ``K [R^T | -R^T C]``.

    Parameters
    ----------
    R_world_cam : (3, 3) array_like
        Camera orientation in the world.
    C_world : (3,) array_like
        Camera centre in the world, metres.
    K : (3, 3) array_like
        Intrinsics, pixels.

    Returns
    -------
    (3, 4) ndarray
    """
    R = np.asarray(R_world_cam, dtype=float)
    C = np.asarray(C_world, dtype=float)
    return np.asarray(K, dtype=float) @ np.hstack([R.T, -(R.T @ C)[:, None]])


def project(P, X) -> np.ndarray:
    """Project scene points.

    Parameters
    ----------
    P : (3, 4) array_like
    X : (N, 3) array_like
        Metres.

    Returns
    -------
    (N, 2) ndarray
        Pixels.
    """
    X = np.asarray(X, dtype=float)
    h = np.hstack([X, np.ones((len(X), 1))]) @ np.asarray(P, dtype=float).T
    return h[:, :2] / h[:, 2:]


def path_pose(experiment: str, s: float, points=PAPER_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Camera pose at fraction ``s`` of an experiment's path.

    Parameters
    ----------
    experiment : {"B", "C", "D", "E", "F"}
    s : float
        0 at the initial pose, 1 at the desired pose.
    points : (N, 3) array_like
        Scene points; their centroid is the pivot of experiment D.

    Returns
    -------
    R_world_cam : (3, 3) ndarray
    C_world : (3,) ndarray
        Metres.
    """
    if experiment not in EXPERIMENTS:
        raise DegenerateGeometryError(
            f"Unknown experiment {experiment!r}. Available: {', '.join(EXPERIMENTS)}."
        )
    euler, t, pivot = EXPERIMENTS[experiment]
    R_end = Rotation.from_euler("xyz", euler, degrees=True)
    R = Slerp([0.0, 1.0], Rotation.concatenate([Rotation.identity(), R_end]))([s])[0]
    C = s * np.asarray(t)
    if pivot:
        c = np.asarray(points, dtype=float).mean(axis=0)
        C = C + c - R.apply(c)
    return R.as_matrix(), C


def path_cameras(experiment: str, s: float, K=PAPER_K, points=PAPER_POINTS):
    """Initial, current (at ``s``) and desired cameras of an experiment.

    Returns
    -------
    P_initial, P_current, P_desired : (3, 4) ndarray
    """
    P_i = pinhole_camera(np.eye(3), np.zeros(3), K)
    P_c = pinhole_camera(*path_pose(experiment, s, points), K)
    P_d = pinhole_camera(*path_pose(experiment, 1.0, points), K)
    return P_i, P_c, P_d
