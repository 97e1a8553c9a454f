"""Synthetic scenes, camera paths and views of the reference paper's experiments.

The one place that builds views of a target from known cameras: the
geometry tests, benchmarks and docs use it, and so do the servo tests and
the conformance kit (:func:`synthetic_views`). Frames: the world frame is
the initial camera frame (x right, y down, z along the optical axis),
metres. The experiments' poses are ``(R_world_cam, C_world)``: the camera's
orientation and centre in the world; :func:`pose_views` takes the servo
components' ``T_world_cam (4, 4)``.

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
from scipy.spatial.transform import Rotation, Slerp

from uvservo.errors import DegenerateGeometryError
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import euler_xyz_deg, make_transform

__all__ = [
    "PAPER_K",
    "PAPER_POINTS",
    "EXPERIMENTS",
    "pinhole_camera",
    "project",
    "path_pose",
    "path_cameras",
    "camera_views",
    "pose_views",
    "poses_about",
    "path_views",
    "synthetic_views",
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


def _with_noise(views: list[np.ndarray], noise_px: float, rng) -> list[np.ndarray]:
    if not noise_px >= 0:
        raise ValueError(f"noise_px must be >= 0 pixels, got {noise_px}")
    if rng is None:
        if noise_px > 0:
            raise ValueError("noise_px > 0 needs rng, a numpy Generator or an int seed")
        return views
    rng = np.random.default_rng(rng)
    return [x + rng.normal(0.0, noise_px, x.shape) for x in views]


def camera_views(cameras, points=PAPER_POINTS, *, noise_px: float = 0.0, rng=None) -> list[np.ndarray]:
    """Views of scene points from known cameras, optionally with pixel noise.

    Parameters
    ----------
    cameras : sequence of (3, 4) array_like
    points : (N, 3) array_like
        Metres.
    noise_px : float
        Standard deviation of Gaussian noise added to every coordinate, pixels.
    rng : numpy.random.Generator or int, optional
        Source of the noise, needed when ``noise_px > 0``. When given, each
        view takes one ``(N, 2)`` draw, also when ``noise_px`` is 0, so the
        draws that follow do not depend on the noise level.

    Returns
    -------
    list of (N, 2) ndarray
        Pixels, one array per camera.
    """
    return _with_noise([project(P, points) for P in cameras], noise_px, rng)


def pose_views(
    poses, K=PAPER_K, points=PAPER_POINTS, *, noise_px: float = 0.0, rng=None
) -> list[np.ndarray]:
    """Views of scene points from cameras at known poses, as the pinhole cameras see them.

    Projects with :func:`uvservo.math.projection.project_points`: points
    behind a camera are NaN. Noise as in :func:`camera_views`.

    Parameters
    ----------
    poses : sequence of (4, 4) array_like
        ``T_world_cam`` of each camera, metres.
    K : (3, 3) array_like
        Intrinsics, pixels.
    points : (N, 3) array_like
        Metres.
    noise_px : float
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    list of (N, 2) ndarray
        Pixels, one array per pose.
    """
    K = np.asarray(K, dtype=float)
    X = np.asarray(points, dtype=float)
    return _with_noise([project_points(K, np.asarray(T, dtype=float), X) for T in poses], noise_px, rng)


def poses_about(T_world_cam, count: int, rng, rotation_deg: float = 2.0, translation_m: float = 0.02) -> list[np.ndarray]:
    """Random poses about a pose, such as the auxiliary teaching views about the desired one.

    Each is ``T_world_cam @ dT``: ``dT`` has ``'xyz'`` Euler angles drawn
    from ``N(0, rotation_deg^2)`` and a translation (camera frame) from
    ``N(0, translation_m^2)``, drawn in that order, pose after pose.

    Parameters
    ----------
    T_world_cam : (4, 4) array_like
    count : int
    rng : numpy.random.Generator or int
    rotation_deg : float
    translation_m : float

    Returns
    -------
    list of (4, 4) ndarray
    """
    T = np.asarray(T_world_cam, dtype=float)
    rng = np.random.default_rng(rng)
    return [
        T @ make_transform(euler_xyz_deg(rng.normal(0.0, rotation_deg, 3)), rng.normal(0.0, translation_m, 3))
        for _ in range(count)
    ]


def path_views(experiment: str, s: float, K=PAPER_K, points=PAPER_POINTS):
    """Cameras and views of an experiment's initial, current (at ``s``) and desired poses.

    Returns
    -------
    cameras : tuple of three (3, 4) ndarray
        As :func:`path_cameras`.
    views : list of three (N, 2) ndarray
        ``points`` seen by them, pixels.
    """
    cameras = path_cameras(experiment, s, K, points)
    return cameras, camera_views(cameras, points)


def synthetic_views(motion: float = 1.0, noise_px: float = 0.0, seed: int = 0) -> dict:
    """Three views of the default 6-point target from known cameras, and teaching views.

    What the conformance kit's feature checks run on. ``motion`` scales the
    motion from the initial camera (the world frame) to the desired one; the
    current camera lies between. The initial, current and desired views get
    Gaussian noise of ``noise_px`` pixels, and six auxiliary teaching views
    are taken about the desired pose, all drawn from one generator seeded
    with ``seed``.

    Returns
    -------
    dict
        ``initial``, ``current``, ``desired`` : (6, 2) ndarray, pixels;
        ``auxiliary`` : list of six (6, 2) ndarray, noise-free;
        ``T_current``, ``T_desired`` : (4, 4) ndarray, ``T_world_cam``;
        ``K`` : (3, 3) ndarray; ``X`` : (6, 3) ndarray, the target, metres.
    """
    K = PAPER_K.copy()
    X = PAPER_POINTS
    T_d = make_transform(euler_xyz_deg([-10 * motion, 8 * motion, 25 * motion]), np.array([0.06, -0.04, 0.12]) * motion)
    T_c = make_transform(euler_xyz_deg([-4 * motion, 5 * motion, 10 * motion]), np.array([0.03, -0.01, 0.05]) * motion)
    rng = np.random.default_rng(seed)
    initial, current, desired = pose_views([np.eye(4), T_c, T_d], K, X, noise_px=noise_px, rng=rng)
    auxiliary = pose_views(poses_about(T_d, 6, rng), K, X)
    return {
        "initial": initial,
        "current": current,
        "desired": desired,
        "auxiliary": auxiliary,
        "T_current": T_c,
        "T_desired": T_d,
        "K": K,
        "X": X,
    }
