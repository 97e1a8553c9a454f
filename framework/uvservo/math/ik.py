"""Inverse kinematics of a serial arm with a standard DH table (the convention of :mod:`uvservo.math.dh`).

A bounded nonlinear least-squares solve of the pose error, continued along
the straight pose path from the seed so the solution is the branch reached
continuously from it; for an arm with the PUMA 560's structure, optionally
the closed form of :mod:`uvservo.math.puma560` along the same path.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation, Slerp

from uvservo.errors import UnreachableError
from uvservo.math.dh import (
    _chain,
    _check_dh,
    _check_limits,
    _check_q,
    _check_transform,
    _jacobian_from_frames,
    _to_matrix,
    forward_kinematics,
    geometric_jacobian,
)
from uvservo.math.puma560 import _closed_form_path, _puma_geometry

__all__ = ["pose_residual", "interpolate_poses", "inverse_kinematics", "inverse_kinematics_path"]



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
