"""Interaction matrices, twist transforms and the camera Jacobian of a calibrated eye-in-hand arm.

The pure math of the calibrated baselines (classical IBVS and PBVS, as in
ViSP and Corke's toolboxes; Chaumette & Hutchinson, "Visual servo control,
Part I", IEEE RAM 2006). Frames: a camera frame has x right, y down, z along
the optical axis. A *twist* ``(6,)`` is ``(v, omega)``: linear velocity (m/s)
of the frame's origin, then angular velocity (rad/s), both expressed in that
frame. The feature Jacobian of a calibrated servo is ``J = L cVe eJe(q)``:

- ``eJe (6, n)``: joint rates to the flange twist, in the flange frame
  (:func:`flange_jacobian`);
- ``cVe (6, 6)``: flange twist to camera twist, from the hand-eye transform
  (:func:`twist_transform` of ``T_cam_flange``);
- ``L (M, 6)``: camera twist to feature rates, the interaction matrix
  (:func:`pixel_point_interaction_matrix`, :func:`pose_interaction_matrix`).

Image points are ``(N, 2)`` pixels, depths ``(N,)`` metres, inverse depths
``(N,)`` 1/m, poses ``(4, 4)`` named for their frames.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from uvservo.math.checks import as_matrix
from uvservo.math.kinematics import forward_kinematics, geometric_jacobian
from uvservo.math.transforms import invert_transform

__all__ = [
    "skew",
    "twist_transform",
    "flange_jacobian",
    "camera_jacobian",
    "normalized_points",
    "point_interaction_matrix",
    "pixel_point_interaction_matrix",
    "theta_u",
    "theta_u_interaction_matrix",
    "pose_feature",
    "pose_interaction_matrix",
    "propagate_depths",
    "inverse_depth_measurement",
]


def skew(v) -> np.ndarray:
    """``[v]x (3, 3)``, the cross-product matrix of ``v (3,)``: ``skew(a) @ b == cross(a, b)``."""
    x, y, z = np.asarray(v, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def twist_transform(T_a_b) -> np.ndarray:
    """``aVb (6, 6)``: a twist of frame b, in b, to the twist of frame a, in a, for frames fixed to one body.

    Parameters
    ----------
    T_a_b : (4, 4) array_like
        Pose of frame b in frame a.

    Returns
    -------
    (6, 6) ndarray
        ``[[R, [t]x R], [0, R]]`` with ``R, t`` of ``T_a_b``; ViSP's ``cVe``
        is ``twist_transform(T_cam_flange)``.
    """
    T = as_matrix(T_a_b, (4, 4), "T_a_b", "twist_transform")
    R, t = T[:3, :3], T[:3, 3]
    V = np.zeros((6, 6))
    V[:3, :3] = R
    V[:3, 3:] = skew(t) @ R
    V[3:, 3:] = R
    return V


def flange_jacobian(dh, q) -> np.ndarray:
    """``eJe (6, n)``: joint rates (rad/s) to the flange twist in the flange frame (the last DH frame).

    Parameters
    ----------
    dh : (n, 4) array_like
        DH table ``[a, alpha, d, offset]`` (m, rad), as in :mod:`uvservo.math.kinematics`.
    q : (n,) array_like
        Joint angles, rad.
    """
    R = forward_kinematics(dh, q)[:3, :3]
    J = geometric_jacobian(dh, q)
    return np.vstack([R.T @ J[:3], R.T @ J[3:]])


def camera_jacobian(dh, q, T_flange_cam) -> np.ndarray:
    """``cVe eJe (6, n)``: joint rates (rad/s) to the camera twist ``(v m/s, omega rad/s)`` in the camera frame.

    Parameters
    ----------
    dh : (n, 4) array_like
        DH table ``[a, alpha, d, offset]`` (m, rad).
    q : (n,) array_like
        Joint angles, rad.
    T_flange_cam : (4, 4) array_like
        The hand-eye transform: the camera's pose in the flange frame, metres.
    """
    T_flange_cam = as_matrix(T_flange_cam, (4, 4), "T_flange_cam", "camera_jacobian")
    return twist_transform(invert_transform(T_flange_cam)) @ flange_jacobian(dh, q)


def normalized_points(uv, K) -> np.ndarray:
    """Normalized image coordinates ``(N, 2)`` of pixels ``uv (N, 2)`` for intrinsics ``K (3, 3)``."""
    uv = np.asarray(uv, dtype=float)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"normalized_points: uv must have shape (N, 2), pixels; got {uv.shape}")
    K = as_matrix(K, (3, 3), "K", "normalized_points")
    h = np.column_stack([uv, np.ones(len(uv))]) @ np.linalg.inv(K).T
    return h[:, :2] / h[:, 2:]


def _depths(Z, n: int, where: str) -> np.ndarray:
    Z = np.asarray(Z, dtype=float)
    if Z.shape != (n,):
        raise ValueError(f"{where}: Z must have shape ({n},), one depth per point, metres; got {Z.shape}")
    if not np.all(np.isfinite(Z) & (Z > 0)):
        raise ValueError(f"{where}: every depth Z must be finite and > 0 metres, got {Z}")
    return Z


def point_interaction_matrix(xy, Z) -> np.ndarray:
    """``L (2N, 6)`` of normalized image points: ``d[x1, y1, x2, ...]/dt = L (v, omega)``.

    Parameters
    ----------
    xy : (N, 2) array_like
        Normalized image coordinates ``(X/Z, Y/Z)``.
    Z : (N,) array_like
        Depth of each point in the camera frame, metres, > 0.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"point_interaction_matrix: xy must have shape (N, 2), got {xy.shape}")
    Z = _depths(Z, len(xy), "point_interaction_matrix")
    x, y, rho = xy[:, 0], xy[:, 1], 1.0 / Z
    zero = np.zeros_like(x)
    Lx = np.column_stack([-rho, zero, x * rho, x * y, -(1.0 + x * x), y])
    Ly = np.column_stack([zero, -rho, y * rho, 1.0 + y * y, -x * y, -x])
    L = np.empty((2 * len(xy), 6))
    L[0::2], L[1::2] = Lx, Ly
    return L


def pixel_point_interaction_matrix(uv, Z, K) -> np.ndarray:
    """``L (2N, 6)`` of pixel points: ``d[u1, v1, u2, ...]/dt = L (v, omega)``, pixels per second.

    Parameters
    ----------
    uv : (N, 2) array_like
        Image points, pixels.
    Z : (N,) array_like
        Depth of each point in the camera frame, metres, > 0.
    K : (3, 3) array_like
        Intrinsics, pixels.
    """
    K = as_matrix(K, (3, 3), "K", "pixel_point_interaction_matrix")
    L = point_interaction_matrix(normalized_points(uv, K), Z)
    A = K[:2, :2]
    out = np.empty_like(L)
    out[0::2] = A[0, 0] * L[0::2] + A[0, 1] * L[1::2]
    out[1::2] = A[1, 1] * L[1::2]
    return out


def theta_u(R) -> np.ndarray:
    """Rotation vector ``theta u (3,)``, rad, of a rotation matrix ``R (3, 3)``; ``theta`` in ``[0, pi]``."""
    R = as_matrix(R, (3, 3), "R", "theta_u")
    return Rotation.from_matrix(R).as_rotvec()


def theta_u_interaction_matrix(tu) -> np.ndarray:
    """``L_thetau (3, 3)``: ``d(theta u)/dt = L_thetau omega``, ``theta u`` of ``R_desired_current``.

    ``omega`` is the current frame's angular velocity in the current frame,
    so ``R_desired_current`` moves by ``R exp([omega dt]x)``, and ``L_thetau``
    is the inverse right Jacobian of SO(3):
    ``I + theta/2 [u]x + (1 - sinc(theta) / sinc^2(theta/2)) [u]x^2``
    (the ``L_thetau`` of Chaumette & Hutchinson 2006, section V, whose
    ``[u]x`` term has the sign of their frame convention). Singular at
    ``theta = 2 pi`` only.

    Parameters
    ----------
    tu : (3,) array_like
        ``theta u``, rad.
    """
    tu = np.asarray(tu, dtype=float)
    if tu.shape != (3,) or not np.all(np.isfinite(tu)):
        raise ValueError(f"theta_u_interaction_matrix: tu must be a finite (3,) rotation vector, rad; got {tu!r}")
    theta = float(np.linalg.norm(tu))
    if theta < 1e-12:
        return np.eye(3)
    U = skew(tu / theta)
    coef = 1.0 - np.sinc(theta / np.pi) / np.sinc(theta / (2.0 * np.pi)) ** 2
    return np.eye(3) + 0.5 * theta * U + coef * (U @ U)


def pose_feature(T_desired_current) -> np.ndarray:
    """PBVS feature ``s (6,)``: ``(t, theta u)`` of the current camera's pose in the desired camera's frame.

    ``t`` (m) is the current camera centre in the desired frame, ``theta u``
    (rad) the rotation ``R_desired_current``; ``s = 0`` at the goal.

    Parameters
    ----------
    T_desired_current : (4, 4) array_like
    """
    T = as_matrix(T_desired_current, (4, 4), "T_desired_current", "pose_feature")
    return np.concatenate([T[:3, 3], theta_u(T[:3, :3])])


def pose_interaction_matrix(s) -> np.ndarray:
    """``L (6, 6)`` of the PBVS feature ``s = (t, theta u)`` of :func:`pose_feature`: ``ds/dt = L (v, omega)``.

    ``[[R_desired_current, 0], [0, L_thetau]]``, the camera twist in the
    current camera frame (Chaumette & Hutchinson 2006, section V.A).

    Parameters
    ----------
    s : (6,) array_like
        ``(t m, theta u rad)``.
    """
    s = np.asarray(s, dtype=float)
    if s.shape != (6,) or not np.all(np.isfinite(s)):
        raise ValueError(f"pose_interaction_matrix: s must be a finite (6,) vector (t m, theta u rad); got {s!r}")
    L = np.zeros((6, 6))
    L[:3, :3] = Rotation.from_rotvec(s[3:]).as_matrix()
    L[3:, 3:] = theta_u_interaction_matrix(s[3:])
    return L


def _relative_motion(xy_a, T_a_b, where: str):
    xy_a = np.asarray(xy_a, dtype=float)
    if xy_a.ndim != 2 or xy_a.shape[1] != 2:
        raise ValueError(f"{where}: xy_a must have shape (N, 2), normalized coordinates; got {xy_a.shape}")
    T = as_matrix(T_a_b, (4, 4), "T_a_b", where)
    return xy_a, T[:3, :3], T[:3, 3]


def propagate_depths(xy_a, Z_a, T_a_b) -> np.ndarray:
    """Depths ``(N,)`` in camera b of the points seen at ``xy_a`` with depths ``Z_a`` in camera a.

    Parameters
    ----------
    xy_a : (N, 2) array_like
        Normalized image coordinates in camera a.
    Z_a : (N,) array_like
        Depths in camera a, metres, > 0.
    T_a_b : (4, 4) array_like
        Pose of camera b in camera a (e.g. from the kinematic model), metres.
    """
    xy_a, R, t = _relative_motion(xy_a, T_a_b, "propagate_depths")
    Z_a = _depths(Z_a, len(xy_a), "propagate_depths")
    P_a = np.column_stack([xy_a, np.ones(len(xy_a))]) * Z_a[:, None]
    return (P_a - t) @ R[:, 2]


def inverse_depth_measurement(xy_a, xy_b, T_a_b) -> tuple[np.ndarray, np.ndarray]:
    """Inverse depths ``(N,)`` in camera b triangulated from two views with a known relative pose.

    Each point satisfies ``xy_a~ x (R xy_b~ + rho_b t) = 0`` (homogeneous
    ``xy~``), linear in ``rho_b = 1 / Z_b``; this is its least-squares
    solution. ``weight = |xy_a~ x t|^2`` is the information the baseline
    gives: divided by the variance of the normalized coordinates it is the
    inverse variance of the measurement (zero for a pure rotation).

    Parameters
    ----------
    xy_a, xy_b : (N, 2) array_like
        Normalized image coordinates of the same points in cameras a and b.
    T_a_b : (4, 4) array_like
        Pose of camera b in camera a, metres.

    Returns
    -------
    rho_b : (N,) ndarray
        1/m; 0 where ``weight`` is 0.
    weight : (N,) ndarray
        ``|xy_a~ x t|^2``, m^2.
    """
    xy_a, R, t = _relative_motion(xy_a, T_a_b, "inverse_depth_measurement")
    xy_b = np.asarray(xy_b, dtype=float)
    if xy_b.shape != xy_a.shape:
        raise ValueError(f"inverse_depth_measurement: xy_b must have the shape of xy_a {xy_a.shape}, got {xy_b.shape}")
    ha = np.column_stack([xy_a, np.ones(len(xy_a))])
    hb = np.column_stack([xy_b, np.ones(len(xy_b))])
    c = np.cross(ha, hb @ R.T)
    d = np.cross(ha, np.broadcast_to(t, ha.shape))
    weight = np.einsum("ij,ij->i", d, d)
    safe = weight > 0
    rho = np.zeros(len(xy_a))
    rho[safe] = -np.einsum("ij,ij->i", c[safe], d[safe]) / weight[safe]
    return rho, weight
