"""Control-law math: pseudo-inverses, gains and saturation."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

from uvservo.errors import SingularJacobianError

__all__ = [
    "pseudo_inverse_solve", "adaptive_gain", "saturate", "respect_joint_limits", "within_joint_limits", "clamp_joint_limits",
]


def pseudo_inverse_solve(J: np.ndarray, e: np.ndarray, damping: float = 0.0, max_condition: float = 1e10) -> np.ndarray:
    """``J^+ e`` for ``J (M, n)``, ``e (M,)``.

    With ``damping = 0`` the Moore-Penrose pseudo-inverse; otherwise the damped
    (Levenberg-Marquardt) inverse ``(J^T J + damping^2 I)^-1 J^T e``.

    Raises SingularJacobianError when ``J`` is not finite, or (undamped) when
    its condition number exceeds ``max_condition``.
    """
    flat = J.ravel()
    # J . J is finite exactly when J is (barring overflow, where the elementwise test decides)
    if not math.isfinite(float(flat.dot(flat))) and not np.isfinite(J).all():
        raise SingularJacobianError("the Jacobian has non-finite entries")
    # LAPACK directly: half the per-call cost of np.linalg.svd on a (27, 6) matrix
    U, sv, Vt, info = lapack.dgesdd(J, full_matrices=0)
    if info != 0:
        raise SingularJacobianError(f"the SVD of the Jacobian did not converge (LAPACK info {info})")
    if sv.size == 0 or sv[0] == 0.0:
        raise SingularJacobianError("the Jacobian is zero")
    if damping > 0.0:
        w = sv / (sv**2 + damping**2)
    else:
        cond = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
        if cond > max_condition:
            raise SingularJacobianError(
                f"the Jacobian is singular: condition number {cond:.3g} exceeds {max_condition:.3g} "
                f"(singular values {np.array2string(sv, precision=3)})"
            )
        w = 1.0 / sv
    return Vt.T @ (w * (U.T @ e))


def adaptive_gain(error_norm: float, gain_at_zero: float, gain_at_infinity: float, slope_at_zero: float) -> float:
    """ViSP's adaptive gain ``(l0 - linf) exp(-l0' x / (l0 - linf)) + linf``.

    High gain near convergence, low gain far from it; ``x`` is the infinity
    norm of the error.
    """
    span = gain_at_zero - gain_at_infinity
    if span <= 0:
        return gain_at_zero
    return float(span * np.exp(-slope_at_zero * error_norm / span) + gain_at_infinity)


def saturate(qdot: np.ndarray, max_speed: float) -> np.ndarray:
    """Scale ``qdot`` uniformly so that no component exceeds ``max_speed`` (keeps its direction)."""
    # max |x| = max(max x, -min x), exactly; NaN compares false either way
    peak = max(float(qdot.max()), -float(qdot.min())) if qdot.size else 0.0
    if peak > max_speed:
        return qdot * (max_speed / peak)
    return qdot


def respect_joint_limits(q: np.ndarray, qdot: np.ndarray, limits: np.ndarray, dt: float, margin: float) -> np.ndarray:
    """Scale ``qdot`` uniformly so that ``q + qdot dt`` stays ``margin`` inside ``limits (n, 2)``.

    Returns the scaled command; raises JointLimitError when a joint already
    at its margin is driven further out (no step toward the goal is left).
    """
    from uvservo.errors import JointLimitError

    # six joints: plain floats beat array calls here (this runs every step)
    scale = 1.0
    for j, (qj, vj, (lo, hi)) in enumerate(zip(q.tolist(), (qdot * dt).tolist(), limits.tolist())):
        if vj == 0.0:
            continue
        room = (hi - margin - qj) if vj > 0.0 else (lo + margin - qj)
        if room * vj <= 0.0:
            raise JointLimitError(
                f"joint {j + 1} is at {np.degrees(qj):.2f} deg, within {np.degrees(margin):.2f} deg of its "
                f"{'upper' if vj > 0 else 'lower'} limit, and the command drives it further out"
            )
        scale = min(scale, room / vj)
    return qdot * scale if scale < 1.0 else qdot


def within_joint_limits(q: np.ndarray, qdot: np.ndarray, limits: np.ndarray, dt: float, margin: float) -> bool:
    """Whether :func:`clamp_joint_limits` leaves ``qdot`` as it is: ``q + qdot dt`` keeps ``margin`` inside
    ``limits (n, 2)``, or each joint outside its margin moves no farther out (its test, on floats)."""
    for qj, vj, (lo, hi) in zip(q.tolist(), qdot.tolist(), limits.tolist()):
        step = vj * dt
        if not (step <= max(hi - margin - qj, 0.0) and step >= min(lo + margin - qj, 0.0)):
            return False
    return True


def clamp_joint_limits(
    q: np.ndarray,
    qdot: np.ndarray,
    limits: np.ndarray,
    dt: float,
    margin: float,
    J: np.ndarray,
    damping: float = 0.0,
    max_condition: float = 1e10,
    min_progress: float = 0.05,
    max_speed: float | None = None,
) -> np.ndarray:
    """Keep ``q + qdot dt`` ``margin`` inside ``limits (n, 2)`` by clamping joints, not by stopping them all.

    A joint whose step would cross its margin moves only up to it; the other
    joints are re-solved, through ``J (M, n)``, for the feature change
    ``J qdot`` that the unconstrained command asked for (joint clamping, as in
    Raunhardt and Boulic's clamping loop). Raises JointLimitError when what
    is left achieves less than ``min_progress`` of that change along it (the
    limit blocks the way to the goal). Re-solved joints are scaled down to
    ``max_speed`` (rad/s) when given.
    """
    from uvservo.errors import JointLimitError, SingularJacobianError

    if within_joint_limits(q, qdot, limits, dt, margin):
        return qdot
    lo = limits[:, 0] + margin - q
    hi = limits[:, 1] - margin - q
    step = qdot * dt
    wanted = J @ qdot
    free = np.ones(q.size, dtype=bool)
    for _ in range(q.size):
        out = free & ((step > np.maximum(hi, 0.0)) | (step < np.minimum(lo, 0.0)))
        if not out.any():
            break
        step[out] = np.clip(step[out], np.minimum(lo[out], 0.0), np.maximum(hi[out], 0.0))
        free &= ~out
        if not free.any():
            break
        residual = wanted * dt - J[:, ~free] @ step[~free]
        try:
            step[free] = pseudo_inverse_solve(J[:, free], residual, damping, max_condition)
        except SingularJacobianError:
            step[free] = 0.0
        peak = float(np.abs(step[free]).max()) / dt if dt > 0 else 0.0
        if max_speed is not None and peak > max_speed:
            step[free] *= max_speed / peak
    ok = (step <= np.maximum(hi, 0.0) + 1e-15) & (step >= np.minimum(lo, 0.0) - 1e-15)
    step[~ok] = 0.0
    qdot_new = step / dt
    w2 = float(wanted @ wanted)
    progress = float(wanted @ (J @ qdot_new)) / w2 if w2 > 0 else 1.0
    if progress < min_progress:
        j = int(np.flatnonzero(~free)[0]) if (~free).any() else 0
        side = "upper" if qdot[j] > 0 else "lower"
        raise JointLimitError(
            f"joint {j + 1} is at {np.degrees(q[j]):.2f} deg, within {np.degrees(margin):.2f} deg of its {side} limit, "
            f"and with it held there the other joints make {100 * max(progress, 0.0):.1f} % of the commanded progress"
        )
    return qdot_new
