"""Serial-arm kinematics with standard Denavit-Hartenberg parameters.

A DH table ``dh`` is an ``(n, 4)`` array, one row per revolute joint, columns
``a`` (m), ``alpha`` (rad), ``d`` (m) and ``theta`` offset (rad). Link ``i``'s
transform is ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with
``theta_i = q_i + offset_i`` (the convention of Corke's Robotics Toolbox).

Poses are ``(4, 4)`` homogeneous transforms. ``T_base`` places frame 0 in the
world; ``T_tool`` places the tool (e.g. a camera) in the last link frame.
Joint vectors are ``(n,)`` radians; joint limits ``(n, 2)`` radians.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation, Slerp

from uvservo.errors import UnreachableError

__all__ = [
    "PUMA560_DH",
    "PUMA560_JOINT_LIMITS_RAD",
    "dh_transform",
    "link_frames",
    "forward_kinematics",
    "DHChain",
    "geometric_jacobian",
    "pose_residual",
    "interpolate_poses",
    "inverse_kinematics",
    "inverse_kinematics_path",
    "puma560_ik_solutions",
]

#: Unimation PUMA 560, standard DH ``[a, alpha, d, offset]`` per joint (m, rad),
#: as ``mdl_puma560`` in Corke's Robotics Toolbox (parameters of Corke &
#: Armstrong-Helouvry, ICRA 1994). Frame 0 is at the shoulder; the last frame is
#: the wrist centre (d6 = 0): mount tools with ``T_tool``.
PUMA560_DH = np.array(
    [
        [0.0, math.pi / 2, 0.0, 0.0],
        [0.4318, 0.0, 0.0, 0.0],
        [0.0203, -math.pi / 2, 0.15005, 0.0],
        [0.0, math.pi / 2, 0.4318, 0.0],
        [0.0, -math.pi / 2, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0],
    ]
)
PUMA560_DH.flags.writeable = False

#: PUMA 560 joint limits ``(6, 2)`` radians, lower then upper. The ``qlim``
#: values of Corke's Robotics Toolbox (``mdl_puma560.m``, RTB-MATLAB 10, and
#: ``models/DH/Puma560.py`` in robotics-toolbox-python), which cite Wang & Chen,
#: "A combined optimization method for solving the inverse kinematics problem
#: of mechanical manipulators", IEEE Trans. Robotics and Automation 7(4), 1991:
#: [-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266] deg.
#: Joints 2-4 are not symmetric about zero in this DH convention.
PUMA560_JOINT_LIMITS_RAD = np.radians(
    [
        [-160.0, 160.0],
        [-45.0, 225.0],
        [-225.0, 45.0],
        [-110.0, 170.0],
        [-100.0, 100.0],
        [-266.0, 266.0],
    ]
)
PUMA560_JOINT_LIMITS_RAD.flags.writeable = False


# ------------------------------------------------------------------ checks


def _check_dh(dh) -> np.ndarray:
    dh = np.asarray(dh, dtype=float)
    if dh.ndim != 2 or dh.shape[1] != 4 or dh.shape[0] < 1:
        raise ValueError(f"dh must have shape (n, 4) with columns a, alpha, d, offset; got shape {dh.shape}")
    return dh


def _check_q(q, n: int, name: str = "q") -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name} must be finite, got {q}")
    return q


def _check_transform(T, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"{name} must have shape (4, 4), got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} must be finite")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ValueError(f"{name} must have a rotation matrix as its upper-left (3, 3) block")
    return T


def _check_limits(joint_limits, n: int) -> np.ndarray:
    lim = np.asarray(joint_limits, dtype=float)
    if lim.shape != (n, 2):
        raise ValueError(f"joint_limits must have shape ({n}, 2), got shape {lim.shape}")
    if not np.all(lim[:, 0] < lim[:, 1]):
        raise ValueError(f"joint_limits must have lower < upper on every joint, got {lim.tolist()}")
    return lim


# ------------------------------------------------------------------ forward


def dh_transform(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    """Standard DH link transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, ``(4, 4)``.

    Parameters
    ----------
    a : link length, m
    alpha : link twist, rad
    d : link offset, m
    theta : joint angle, rad
    """
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _chain(dh: np.ndarray, q: np.ndarray, T0, keep: bool):
    """Compose the link transforms in plain Python floats (faster than numpy for 4x4).

    Returns the final ``(R columns, p)`` and, if ``keep``, the list of every frame.
    """
    if T0 is None:
        x0, x1, x2 = 1.0, 0.0, 0.0
        y0, y1, y2 = 0.0, 1.0, 0.0
        z0, z1, z2 = 0.0, 0.0, 1.0
        p0, p1, p2 = 0.0, 0.0, 0.0
    else:
        (x0, y0, z0, p0), (x1, y1, z1, p1), (x2, y2, z2, p2) = T0[:3].tolist()
    frames = [(x0, x1, x2, y0, y1, y2, z0, z1, z2, p0, p1, p2)] if keep else None
    cos, sin = math.cos, math.sin
    for (a, alpha, d, offset), qi in zip(dh.tolist(), q.tolist()):
        th = qi + offset
        ct, st = cos(th), sin(th)
        ca, sa = cos(alpha), sin(alpha)
        # post-multiplying by A_i only mixes the current axes, so update them as scalars:
        # x' = ct x + st y, y' = ca v + sa z, z' = ca z - sa v with v = ct y - st x
        u0, u1, u2 = ct * x0 + st * y0, ct * x1 + st * y1, ct * x2 + st * y2
        v0, v1, v2 = ct * y0 - st * x0, ct * y1 - st * x1, ct * y2 - st * x2
        p0, p1, p2 = p0 + d * z0 + a * u0, p1 + d * z1 + a * u1, p2 + d * z2 + a * u2
        x0, x1, x2 = u0, u1, u2
        y0, y1, y2 = ca * v0 + sa * z0, ca * v1 + sa * z1, ca * v2 + sa * z2
        z0, z1, z2 = ca * z0 - sa * v0, ca * z1 - sa * v1, ca * z2 - sa * v2
        if keep:
            frames.append((x0, x1, x2, y0, y1, y2, z0, z1, z2, p0, p1, p2))
    return (x0, x1, x2, y0, y1, y2, z0, z1, z2, p0, p1, p2), frames


def _to_matrix(f) -> np.ndarray:
    x0, x1, x2, y0, y1, y2, z0, z1, z2, p0, p1, p2 = f
    return np.array([[x0, y0, z0, p0], [x1, y1, z1, p1], [x2, y2, z2, p2], [0.0, 0.0, 0.0, 1.0]])


def link_frames(dh, q, T_base=None) -> np.ndarray:
    """Poses of frames 0..n in the world, ``(n + 1, 4, 4)``.

    Frame 0 is ``T_base`` (identity when None); frame i is after joint i.

    Parameters
    ----------
    dh : (n, 4) array, DH table ``[a, alpha, d, offset]`` (m, rad)
    q : (n,) array, joint angles, rad
    T_base : (4, 4) array, optional, pose of frame 0 in the world
    """
    dh = _check_dh(dh)
    q = _check_q(q, len(dh))
    T0 = None if T_base is None else _check_transform(T_base, "T_base")
    _, frames = _chain(dh, q, T0, keep=True)
    return np.stack([_to_matrix(f) for f in frames])


def forward_kinematics(dh, q, T_base=None, T_tool=None) -> np.ndarray:
    """Pose of the tool in the world, ``(4, 4)``: ``T_base @ A_1 ... A_n @ T_tool``.

    Parameters
    ----------
    dh : (n, 4) array, DH table ``[a, alpha, d, offset]`` (m, rad)
    q : (n,) array, joint angles, rad
    T_base : (4, 4) array, optional, pose of frame 0 in the world
    T_tool : (4, 4) array, optional, pose of the tool in the last link frame
    """
    dh = np.asarray(dh, dtype=float)
    q = np.asarray(q, dtype=float)
    if dh.ndim != 2 or dh.shape[1] != 4 or q.shape != (dh.shape[0],):
        _check_dh(dh)
        _check_q(q, len(dh))
    f, _ = _chain(dh, q, None if T_base is None else np.asarray(T_base, dtype=float), keep=False)
    T = _to_matrix(f)
    return T if T_tool is None else T @ np.asarray(T_tool, dtype=float)


class DHChain:
    """Forward kinematics of one arm, its DH table and tool fixed once: for poses at every servo step.

    ``DHChain(dh, T_tool).pose(q)`` equals ``forward_kinematics(dh, q,
    T_tool=T_tool)`` to the last bit; the table's trigonometry and the checks
    of ``dh`` and ``T_tool`` are done once, here.

    Parameters
    ----------
    dh : (n, 4) array, DH table ``[a, alpha, d, offset]`` (m, rad)
    T_tool : (4, 4) array, optional, pose of the tool in the last link frame
    """

    def __init__(self, dh, T_tool=None):
        dh = _check_dh(dh)
        self.n = len(dh)
        self._links = [
            (float(a), math.cos(alpha), math.sin(alpha), float(d), float(offset)) for a, alpha, d, offset in dh.tolist()
        ]
        self._T_tool = None if T_tool is None else _check_transform(T_tool, "T_tool").copy()

    def pose(self, q: np.ndarray) -> np.ndarray:
        """Pose ``(4, 4)`` of the tool at joints ``q (n,)`` rad (finite; only the length is checked)."""
        values = q.tolist() if isinstance(q, np.ndarray) else list(q)
        if len(values) != self.n:
            raise ValueError(f"q must have shape ({self.n},), got {np.shape(q)}")
        x0, x1, x2 = 1.0, 0.0, 0.0
        y0, y1, y2 = 0.0, 1.0, 0.0
        z0, z1, z2 = 0.0, 0.0, 1.0
        p0, p1, p2 = 0.0, 0.0, 0.0
        cos, sin = math.cos, math.sin
        # the arithmetic of _chain, operation for operation
        for (a, ca, sa, d, offset), qi in zip(self._links, values):
            th = qi + offset
            ct, st = cos(th), sin(th)
            u0, u1, u2 = ct * x0 + st * y0, ct * x1 + st * y1, ct * x2 + st * y2
            v0, v1, v2 = ct * y0 - st * x0, ct * y1 - st * x1, ct * y2 - st * x2
            p0, p1, p2 = p0 + d * z0 + a * u0, p1 + d * z1 + a * u1, p2 + d * z2 + a * u2
            x0, x1, x2 = u0, u1, u2
            y0, y1, y2 = ca * v0 + sa * z0, ca * v1 + sa * z1, ca * v2 + sa * z2
            z0, z1, z2 = ca * z0 - sa * v0, ca * z1 - sa * v1, ca * z2 - sa * v2
        T = np.array([[x0, y0, z0, p0], [x1, y1, z1, p1], [x2, y2, z2, p2], [0.0, 0.0, 0.0, 1.0]])
        return T if self._T_tool is None else T @ self._T_tool


def geometric_jacobian(dh, q, T_tool=None, T_base=None) -> np.ndarray:
    """Geometric Jacobian of the tool point, ``(6, n)``, world frame.

    Rows 0-2 map joint rates (rad/s) to the tool origin's linear velocity
    (m/s), rows 3-5 to the tool's angular velocity (rad/s), both in world
    coordinates.

    Parameters
    ----------
    dh : (n, 4) array, DH table ``[a, alpha, d, offset]`` (m, rad)
    q : (n,) array, joint angles, rad
    T_tool : (4, 4) array, optional, pose of the tool in the last link frame
    T_base : (4, 4) array, optional, pose of frame 0 in the world
    """
    dh = np.asarray(dh, dtype=float)
    q = np.asarray(q, dtype=float)
    if dh.ndim != 2 or dh.shape[1] != 4 or q.shape != (dh.shape[0],):
        _check_dh(dh)
        _check_q(q, len(dh))
    last, frames = _chain(dh, q, None if T_base is None else np.asarray(T_base, dtype=float), keep=True)
    return _jacobian_from_frames(last, frames, T_tool)


def _jacobian_from_frames(last, frames, T_tool) -> np.ndarray:
    """:func:`geometric_jacobian` from the frames of :func:`_chain` (``keep=True``)."""
    x0, x1, x2, y0, y1, y2, z0, z1, z2, p0, p1, p2 = last
    if T_tool is not None:
        t0, t1, t2 = np.asarray(T_tool, dtype=float)[:3, 3].tolist()
        p0, p1, p2 = (
            p0 + x0 * t0 + y0 * t1 + z0 * t2,
            p1 + x1 * t0 + y1 * t1 + z1 * t2,
            p2 + x2 * t0 + y2 * t1 + z2 * t2,
        )
    rows = []
    for f in frames[:-1]:
        a0, a1, a2 = f[6], f[7], f[8]
        r0, r1, r2 = p0 - f[9], p1 - f[10], p2 - f[11]
        rows.append((a1 * r2 - a2 * r1, a2 * r0 - a0 * r2, a0 * r1 - a1 * r0, a0, a1, a2))
    return np.array(rows).T.copy()


# ------------------------------------------------------------------ inverse


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``(3,)`` of a rotation matrix ``R (3, 3)``: ``Rotation.from_matrix(R).as_rotvec()``.

    For a matrix orthonormal to 1e-14 with a positive determinant (every
    product of poses here), scipy's own arithmetic (Markley's quaternion, then
    the rotation vector) in plain floats, to the last bit and at a tenth of
    its cost (the IK evaluates it at every iteration); anything else through
    scipy, which orthogonalizes or rejects it.
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = R.tolist()
    g = (
        m00 * m00 + m01 * m01 + m02 * m02 - 1.0, m10 * m10 + m11 * m11 + m12 * m12 - 1.0,
        m20 * m20 + m21 * m21 + m22 * m22 - 1.0, m00 * m10 + m01 * m11 + m02 * m12,
        m00 * m20 + m01 * m21 + m02 * m22, m10 * m20 + m11 * m21 + m12 * m22,
    )
    det = m00 * (m11 * m22 - m12 * m21) - m01 * (m10 * m22 - m12 * m20) + m02 * (m10 * m21 - m11 * m20)
    if not (max(abs(v) for v in g) <= 1e-14 and det > 0.0):
        return Rotation.from_matrix(R).as_rotvec()
    trace = m00 + m11 + m22
    decision = (m00, m11, m22, trace)
    choice = max(range(4), key=decision.__getitem__)  # the first largest, as argmax
    if choice == 0:
        x, y, z, w = 1 - trace + 2 * m00, m10 + m01, m20 + m02, m21 - m12
    elif choice == 1:
        x, y, z, w = m01 + m10, 1 - trace + 2 * m11, m21 + m12, m02 - m20
    elif choice == 2:
        x, y, z, w = m02 + m20, m12 + m21, 1 - trace + 2 * m22, m10 - m01
    else:
        x, y, z, w = m21 - m12, m02 - m20, m10 - m01, 1 + trace
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    angle = 2 * math.atan2(math.sqrt(x * x + y * y + z * z), w)
    if angle <= 1e-3:
        a2 = angle * angle
        scale = 2 + a2 / 12 + 7 * a2 * a2 / 2880
    else:
        scale = angle / math.sin(angle / 2)
    return np.array([scale * x, scale * y, scale * z])


def pose_residual(T: np.ndarray, T_target: np.ndarray) -> np.ndarray:
    """Pose error ``(6,)``: position ``p - p_target`` (m) then rotation vector of
    ``R R_target^T`` (rad), both in world coordinates."""
    e = np.empty(6)
    e[:3] = T[:3, 3] - T_target[:3, 3]
    e[3:] = _rotvec(T[:3, :3] @ T_target[:3, :3].T)
    return e


def _inv_left_jacobian_so3(phi: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian of SO(3): d(log R)/dt = J_l^-1(phi) omega for a left perturbation."""
    theta = float(np.linalg.norm(phi))
    K = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if theta < 1e-6:
        return np.eye(3) - 0.5 * K + K @ K / 12.0
    coef = 1.0 / theta**2 - (1.0 + math.cos(theta)) / (2.0 * theta * math.sin(theta))
    return np.eye(3) - 0.5 * K + coef * (K @ K)


def interpolate_poses(T_a, T_b, n_poses: int) -> np.ndarray:
    """``n_poses`` poses ``(n_poses, 4, 4)`` from ``T_a`` to ``T_b`` inclusive:
    linear in position, shortest-arc slerp in rotation."""
    T_a = _check_transform(T_a, "T_a")
    T_b = _check_transform(T_b, "T_b")
    if n_poses < 2:
        raise ValueError(f"n_poses must be at least 2, got {n_poses}")
    s = np.linspace(0.0, 1.0, n_poses)
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T_a[:3, :3], T_b[:3, :3]])))
    out = np.tile(np.eye(4), (n_poses, 1, 1))
    out[:, :3, :3] = slerp(s).as_matrix()
    out[:, :3, 3] = (1.0 - s)[:, None] * T_a[:3, 3] + s[:, None] * T_b[:3, 3]
    out[0], out[-1] = T_a, T_b
    return out


def _solve(dh, T_target, q0, lim, T_base, T_tool, tol_m, tol_rad):
    """Bounded Levenberg-Marquardt-like solve (scipy trust-region reflective)."""
    n = len(dh)
    T0 = None if T_base is None else np.asarray(T_base, dtype=float)
    R_target_T = T_target[:3, :3].T
    cache: dict = {}

    def at(q):
        """The chain's frames, the pose and the pose error at ``q``, computed once per point."""
        key = q.tobytes()
        if cache.get("key") != key:
            last, frames = _chain(dh, q, T0, keep=True)
            T = _to_matrix(last)
            T = T if T_tool is None else T @ np.asarray(T_tool, dtype=float)
            e = np.empty(6)
            e[:3] = T[:3, 3] - T_target[:3, 3]
            e[3:] = _rotvec(T[:3, :3] @ R_target_T)
            cache.update(key=key, last=last, frames=frames, e=e)
        return cache

    def fun(q):
        return at(q)["e"].copy()

    def jac(q):
        c = at(q)
        J = _jacobian_from_frames(c["last"], c["frames"], T_tool)
        J[3:] = _inv_left_jacobian_so3(c["e"][3:]) @ J[3:]
        return J

    # keep the start strictly inside the bounds, as trf requires
    span = lim[:, 1] - lim[:, 0]
    q0 = np.clip(q0, lim[:, 0] + 1e-9 * span, lim[:, 1] - 1e-9 * span)
    res = least_squares(
        fun, q0, jac=jac, bounds=(lim[:, 0], lim[:, 1]), method="trf",
        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=100 * n, x_scale=1.0,
    )
    q = np.clip(res.x, lim[:, 0], lim[:, 1])
    e = fun(q)
    ep, er = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))
    return q, ep, er, (ep <= tol_m and er <= tol_rad)


def _newton_step(dh, T_target, q, T_base, T_tool) -> np.ndarray:
    """One Gauss-Newton step on the pose error from ``q``, with the Jacobian :func:`_solve` uses."""
    e = pose_residual(forward_kinematics(dh, q, T_base, T_tool), T_target)
    J = geometric_jacobian(dh, q, T_tool, T_base)
    J[3:] = _inv_left_jacobian_so3(e[3:]) @ J[3:]
    try:
        return q - np.linalg.solve(J, e)
    except np.linalg.LinAlgError:
        return q


def _seeds(q_seed: np.ndarray, lim: np.ndarray, n_random: int):
    """Deterministic alternative seeds: wrist flip, then fixed pseudo-random points."""
    yield q_seed
    if len(q_seed) == 6:
        flip = q_seed + np.array([0.0, 0.0, 0.0, math.pi, 0.0, math.pi])
        flip[4] = -q_seed[4]
        for k in (3, 5):  # bring the flipped joints back inside their limits if possible
            if flip[k] > lim[k, 1]:
                flip[k] -= 2 * math.pi
        yield flip
    rng = np.random.default_rng(20110101)
    for _ in range(n_random):
        near = q_seed + rng.normal(scale=0.5, size=len(q_seed))
        yield near
    for _ in range(n_random):
        yield rng.uniform(lim[:, 0], lim[:, 1])


# ------------------------------------------------------------------ closed form (PUMA 560)

#: link twists of the PUMA 560's standard DH table, which the closed form relies on
_PUMA_ALPHAS = (math.pi / 2, 0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0)


def _puma_geometry(dh: np.ndarray) -> tuple[float, float, float, float] | None:
    """``(a2, a3, d3, d4)`` when ``dh (n, 4)`` has the PUMA 560's structure (spherical wrist), else None."""
    if dh.shape != (6, 4) or not np.allclose(dh[:, 1], _PUMA_ALPHAS, rtol=0.0, atol=1e-12):
        return None
    a, d = dh[:, 0], dh[:, 2]
    if a[0] != 0.0 or a[3] != 0.0 or a[4] != 0.0 or a[5] != 0.0 or d[0] != 0.0 or d[1] != 0.0:
        return None
    if d[4] != 0.0 or d[5] != 0.0 or a[1] <= 0.0:
        return None
    return float(a[1]), float(a[2]), float(d[2]), float(d[3])


def _rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def puma560_ik_solutions(T_flange, dh=PUMA560_DH) -> np.ndarray:
    """Every closed-form joint solution ``(k, 6)`` rad, ``k <= 8``, of an arm with the PUMA 560's structure.

    The last link frame (the wrist centre, where the DH table ends) at pose
    ``T_flange (4, 4)`` in frame 0: shoulder left and right, elbow up and
    down, wrist flipped or not (Paul, Shimano and Mayer's solution, in the
    DH convention of :data:`PUMA560_DH`). Angles are in ``(-pi, pi]`` before
    the table's offsets are taken off; joint limits are not applied, and an
    unreachable wrist centre gives fewer (or no) solutions. At a wrist
    singularity (``q5 = 0``) joints 4 and 6 are split arbitrarily.

    Raises ValueError when ``dh`` does not have the PUMA 560's structure
    (twists ``[pi/2, 0, -pi/2, pi/2, -pi/2, 0]``, a spherical wrist, the
    shoulder offset in ``d3``).
    """
    dh = _check_dh(dh)
    geometry = _puma_geometry(dh)
    if geometry is None:
        raise ValueError("puma560_ik_solutions needs a DH table with the PUMA 560's structure")
    a2, a3, d3, d4 = geometry
    T = np.asarray(T_flange, dtype=float)
    offsets = dh[:, 3]
    wx, wy, wz = T[:3, 3].tolist()
    R06 = T[:3, :3]
    out = []
    r2 = wx * wx + wy * wy
    if r2 <= d3 * d3:
        return np.empty((0, 6))
    phi = math.atan2(wy, wx)
    lean = math.asin(d3 / math.sqrt(r2))
    L2 = math.hypot(a3, d4)
    beta = math.atan2(d4, a3)
    for th1 in (phi + lean, phi + math.pi - lean):
        c1, s1 = math.cos(th1), math.sin(th1)
        rho = wx * c1 + wy * s1  # the wrist centre in the arm's vertical plane: (rho, wz)
        D = (rho * rho + wz * wz - a2 * a2 - L2 * L2) / (2.0 * a2 * L2)
        if abs(D) > 1.0:
            continue
        for elbow in (math.acos(D), -math.acos(D)):
            th3 = elbow - beta
            th2 = math.atan2(wz, rho) - math.atan2(L2 * math.sin(elbow), a2 + L2 * math.cos(elbow))
            # R_03 = Rz(th1) Rx(pi/2) Rz(th2 + th3) Rx(-pi/2)
            R01 = _rot_z(th1) @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
            R03 = R01 @ _rot_z(th2 + th3) @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
            # R_36 = Rz(th4) Ry(-th5) Rz(th6)
            R = R03.T @ R06
            c5 = max(-1.0, min(1.0, float(R[2, 2])))
            s5 = math.hypot(float(R[0, 2]), float(R[1, 2]))
            for sign in (1.0, -1.0):
                th5 = math.atan2(sign * s5, c5)
                if s5 > 1e-12:
                    th4 = math.atan2(-sign * R[1, 2], -sign * R[0, 2])
                    th6 = math.atan2(-sign * R[2, 1], sign * R[2, 0])
                else:  # q5 = 0 or pi: only th4 -/+ th6 is fixed; all of it in th6
                    th4 = 0.0
                    th6 = math.atan2(float(R[1, 0]), float(R[0, 0])) * (1.0 if c5 > 0 else -1.0)
                theta = np.array([th1, th2, th3, th4, th5, th6])
                out.append(np.angle(np.exp(1j * (theta - offsets))))
    return np.array(out).reshape(-1, 6)


def _nearest_branch(solutions: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
    """The solution nearest ``q_prev`` once every joint is unwrapped by whole turns to the nearest of it."""
    unwrapped = q_prev + np.angle(np.exp(1j * (solutions - q_prev)))
    return unwrapped[int(np.argmin(np.linalg.norm(unwrapped - q_prev, axis=1)))]


#: the closed-form path is trusted only while the wrist keeps |sin q5| above this
#: (nearer its singularity, the numerical continuation may split joints 4 and 6 otherwise)
_WRIST_CLEARANCE = 0.1


def _closed_form_path(geometry_dh, T_path, q_seed, lim, T_base, T_tool) -> np.ndarray | None:
    """Follow the closed-form branch nearest ``q_seed`` along ``T_path (k, 4, 4)``; None where it is not trusted.

    Not trusted: a pose with no solution, a solution outside the joint
    limits, or one near the wrist singularity.
    """
    T_base_inv = None if T_base is None else invert_rigid(T_base)
    T_tool_inv = None if T_tool is None else invert_rigid(T_tool)
    q = q_seed
    for T in T_path:
        T_flange = T if T_tool_inv is None else T @ T_tool_inv
        if T_base_inv is not None:
            T_flange = T_base_inv @ T_flange
        solutions = puma560_ik_solutions(T_flange, geometry_dh)
        if not len(solutions):
            return None
        q = _nearest_branch(solutions, q)
        if abs(math.sin(float(q[4] + geometry_dh[4, 3]))) < _WRIST_CLEARANCE:
            return None
        if np.any(q < lim[:, 0]) or np.any(q > lim[:, 1]):
            return None
    return q


def invert_rigid(T: np.ndarray) -> np.ndarray:
    """Inverse ``(4, 4)`` of a rigid transform."""
    out = np.eye(4)
    R = T[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def inverse_kinematics(
    dh,
    T_target,
    q_seed,
    joint_limits,
    T_tool=None,
    T_base=None,
    *,
    tol_m: float = 1e-10,
    tol_rad: float = 1e-10,
    max_step_m: float = 0.05,
    max_step_rad: float = math.radians(10.0),
    n_random_seeds: int = 8,
    closed_form: bool = False,
) -> np.ndarray:
    """Joint angles ``(n,)`` within ``joint_limits`` that put the tool at ``T_target``.

    Solves the pose error by bounded nonlinear least squares. When the
    target is far from the seed's pose, it first follows the straight path
    (linear position, shortest-arc rotation) from ``FK(q_seed)`` to the
    target in steps of at most ``max_step_m`` / ``max_step_rad``, so the
    solution is the branch reached continuously from ``q_seed`` (e.g. a
    170 deg roll lands on the joint-6 angle turned the same way). If that
    fails it solves from the seed directly and then from a few deterministic
    seeds (wrist flip, points near the seed, points spread over the limits),
    returning the solution closest to ``q_seed``.

    Parameters
    ----------
    dh : (n, 4) array, DH table ``[a, alpha, d, offset]`` (m, rad)
    T_target : (4, 4) array, desired tool pose in the world
    q_seed : (n,) array, rad, starting guess
    joint_limits : (n, 2) array, rad, lower and upper
    T_tool, T_base : (4, 4) arrays, optional, as in :func:`forward_kinematics`
    tol_m, tol_rad : accepted position (m) and rotation (rad) error
    max_step_m, max_step_rad : largest step of the path continuation
    n_random_seeds : number of seeds near ``q_seed`` and over the limits to try
    closed_form : for an arm with the PUMA 560's structure, follow the path by
        :func:`puma560_ik_solutions` (the branch nearest the previous pose at
        every step) and polish the end with one Newton step, instead of a
        numerical solve per step: about 5 times faster, the same branch, and
        joint angles within ~1e-13 rad of the numerical ones (not to the last
        bit). Where that path leaves the joint limits, loses its solution or
        nears the wrist singularity, the numerical continuation runs instead.

    Raises
    ------
    UnreachableError
        When no seed reaches the tolerances within the limits; the message
        gives the smallest residual position and rotation error found.
    """
    dh = _check_dh(dh)
    n = len(dh)
    T_target = _check_transform(T_target, "T_target")
    q_seed = _check_q(q_seed, n, "q_seed")
    lim = _check_limits(joint_limits, n)
    if T_tool is not None:
        T_tool = _check_transform(T_tool, "T_tool")
    if T_base is not None:
        T_base = _check_transform(T_base, "T_base")
    q_in = np.clip(q_seed, lim[:, 0], lim[:, 1])

    # path continuation from the seed's own pose
    T_start = forward_kinematics(dh, q_in, T_base, T_tool)
    dist = float(np.linalg.norm(T_target[:3, 3] - T_start[:3, 3]))
    angle = float(np.linalg.norm(_rotvec(T_start[:3, :3].T @ T_target[:3, :3])))
    n_steps = max(1, math.ceil(dist / max_step_m), math.ceil(angle / max_step_rad))
    if closed_form and _puma_geometry(dh) is not None:
        # the PUMA 560's closed form along the same path, one Newton step polishing it: the branch the
        # numerical continuation reaches, where it can be trusted (else the continuation below)
        path = interpolate_poses(T_start, T_target, n_steps + 1)[1:] if n_steps > 1 else T_target[None]
        q = _closed_form_path(dh, path, q_in, lim, T_base, T_tool)
        if q is not None:
            q = np.clip(_newton_step(dh, T_target, q, T_base, T_tool), lim[:, 0], lim[:, 1])
            e = pose_residual(forward_kinematics(dh, q, T_base, T_tool), T_target)
            if float(np.linalg.norm(e[:3])) <= tol_m and float(np.linalg.norm(e[3:])) <= tol_rad:
                return q
    best = (math.inf, math.inf, None)
    if n_steps > 1:
        q = q_in
        ok = True
        for T_k in interpolate_poses(T_start, T_target, n_steps + 1)[1:-1]:
            q, ep, er, ok = _solve(dh, T_k, q, lim, T_base, T_tool, 1e-6, 1e-6)
            if not ok:
                break
        if ok:
            q, ep, er, ok = _solve(dh, T_target, q, lim, T_base, T_tool, tol_m, tol_rad)
            if ok:
                return q
            best = (ep, er, q)

    found = []
    for seed in _seeds(q_in, lim, n_random_seeds):
        q, ep, er, ok = _solve(dh, T_target, seed, lim, T_base, T_tool, tol_m, tol_rad)
        if ok:
            found.append(q)
            if len(found) >= 2 or seed is q_in:
                break
        elif ep + er < best[0] + best[1]:
            best = (ep, er, q)
    if found:
        return min(found, key=lambda x: float(np.linalg.norm(x - q_in)))
    ep, er, q = best
    raise UnreachableError(
        f"No joint solution within the joint limits reaches the target pose to "
        f"{tol_m:g} m / {tol_rad:g} rad: the best found leaves a position error of "
        f"{ep:.3g} m and a rotation error of {er:.3g} rad ({math.degrees(er):.3g} deg)"
        + ("" if q is None else f" at q = {np.round(q, 4).tolist()} rad")
    )


def inverse_kinematics_path(dh, T_path, q_seed, joint_limits, T_tool=None, T_base=None, **kwargs) -> np.ndarray:
    """Joint path ``(k, n)`` through the poses ``T_path (k, 4, 4)``, each solved
    from the previous solution (the first from ``q_seed``).

    Keyword arguments go to :func:`inverse_kinematics`. Raises
    :class:`~uvservo.errors.UnreachableError` naming the first pose that
    cannot be reached.
    """
    T_path = np.asarray(T_path, dtype=float)
    if T_path.ndim != 3 or T_path.shape[1:] != (4, 4):
        raise ValueError(f"T_path must have shape (k, 4, 4), got shape {T_path.shape}")
    q = q_seed
    out = []
    for k, T in enumerate(T_path):
        try:
            q = inverse_kinematics(dh, T, q, joint_limits, T_tool, T_base, **kwargs)
        except UnreachableError as err:
            raise UnreachableError(f"pose {k} of {len(T_path)} on the path: {err}") from None
        out.append(q)
    return np.array(out)
