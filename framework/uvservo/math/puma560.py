"""The Unimation PUMA 560: its standard DH table, joint limits and closed-form inverse kinematics.

The DH convention is :mod:`uvservo.math.dh`'s. :func:`puma560_model` is the
arm as a :class:`~uvservo.math.kinematic_model.KinematicModel`.
"""

from __future__ import annotations

import math

import numpy as np

from uvservo.math.dh import _check_dh
from uvservo.math.kinematic_model import DHModel
from uvservo.math.transforms import invert_transform

__all__ = ["PUMA560_DH", "PUMA560_JOINT_LIMITS_RAD", "puma560_ik_solutions", "puma560_model"]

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


def puma560_model() -> DHModel:
    """The PUMA 560 as a kinematic model: :data:`PUMA560_DH`, its flange the wrist centre, and
    :data:`PUMA560_JOINT_LIMITS_RAD`."""
    return DHModel(PUMA560_DH, PUMA560_JOINT_LIMITS_RAD, name="puma560")


# ------------------------------------------------------------------ closed form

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
    T_base_inv = None if T_base is None else invert_transform(T_base)
    T_tool_inv = None if T_tool is None else invert_transform(T_tool)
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
