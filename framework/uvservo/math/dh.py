"""Serial-arm kinematics with standard Denavit-Hartenberg parameters: forward kinematics and the Jacobian.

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

__all__ = [
    "dh_transform",
    "link_frames",
    "forward_kinematics",
    "DHChain",
    "geometric_jacobian",
]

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


def _arrays(dh, q) -> tuple[np.ndarray, np.ndarray]:
    """``dh (n, 4)`` and ``q (n,)`` as float arrays, checked in full only when their shapes are wrong."""
    dh = np.asarray(dh, dtype=float)
    q = np.asarray(q, dtype=float)
    if dh.ndim != 2 or dh.shape[1] != 4 or q.shape != (dh.shape[0],):
        _check_dh(dh)
        _check_q(q, len(dh))
    return dh, q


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


def _links(dh: np.ndarray) -> list[tuple[float, float, float, float, float]]:
    """``(a, cos alpha, sin alpha, d, offset)`` of every row of ``dh (n, 4)``, as floats."""
    return [(a, math.cos(alpha), math.sin(alpha), d, offset) for a, alpha, d, offset in dh.tolist()]


def _compose(links, q_values, T0, keep: bool):
    """Compose the link transforms in plain Python floats (faster than numpy for 4x4).

    ``links`` as :func:`_links` gives them, ``q_values`` the joint angles as
    floats, ``T0 (4, 4)`` the pose of frame 0 (identity when None). Returns
    the final ``(R columns, p)`` and, if ``keep``, the list of every frame.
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
    for (a, ca, sa, d, offset), qi in zip(links, q_values):
        th = qi + offset
        ct, st = cos(th), sin(th)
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


def _chain(dh: np.ndarray, q: np.ndarray, T0, keep: bool):
    """:func:`_compose` of the DH table ``dh (n, 4)`` at joints ``q (n,)``."""
    return _compose(_links(dh), q.tolist(), T0, keep)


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
    dh, q = _arrays(dh, q)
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
        self._links = _links(dh)
        self._T_tool = None if T_tool is None else _check_transform(T_tool, "T_tool").copy()

    def pose(self, q: np.ndarray) -> np.ndarray:
        """Pose ``(4, 4)`` of the tool at joints ``q (n,)`` rad (finite; only the length is checked)."""
        values = q.tolist() if isinstance(q, np.ndarray) else list(q)
        if len(values) != self.n:
            raise ValueError(f"q must have shape ({self.n},), got {np.shape(q)}")
        T = _to_matrix(_compose(self._links, values, None, False)[0])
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
    dh, q = _arrays(dh, q)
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


