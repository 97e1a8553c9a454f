"""The goal-Jacobian blend: near the goal the control law leans on ``J_desired``.

With image noise that changes between frames, the robot's steps near the
goal are small and the differences of its samples mostly noise, while
``J_desired`` was measured at the goal at teaching with averaged frames.
Within ``run.goal_jacobian_px`` of the final goal the law's Jacobian is
``w J_desired + (1 - w) J``, ``w`` growing linearly from 0 to 1 at the
convergence tolerance.
"""

from __future__ import annotations

import numpy as np

from uvservo.config import RunConfig

__all__ = ["GoalJacobianBlend", "goal_jacobian_blend"]


class GoalJacobianBlend:
    """``J -> w J_desired + (1 - w) J`` with ``w = (within_px - e) / (within_px - tolerance_px)`` clipped to [0, 1].

    Parameters
    ----------
    within_px : float
        Image error, px, below which the blend starts (``run.goal_jacobian_px``).
    """

    def __init__(self, within_px: float):
        self.within_px = within_px

    def weight(self, image_error_px: float, tolerance_px: float) -> float:
        """``w`` in [0, 1] at image error ``image_error_px`` (px) for the tolerance ``tolerance_px`` (px)."""
        w = (self.within_px - image_error_px) / max(self.within_px - tolerance_px, 1e-12)
        return min(w, 1.0) if w > 0.0 else 0.0

    def __call__(self, J: np.ndarray, J_desired: np.ndarray, image_error_px: float, tolerance_px: float) -> np.ndarray:
        """The law's Jacobian ``(M, n)`` from the estimate ``J (M, n)`` and ``J_desired (M, n)``."""
        w = (self.within_px - image_error_px) / max(self.within_px - tolerance_px, 1e-12)
        if w > 0.0:
            w = min(w, 1.0)
            return w * J_desired + (1.0 - w) * J
        return J


def goal_jacobian_blend(run: RunConfig, frame_noise_px: float, analytic: bool = False) -> GoalJacobianBlend | None:
    """The blend ``run`` asks for: only with noise that changes between frames (``frame_noise_px > 0``), for
    an estimator that learns its Jacobian, and unless ``run.goal_jacobian_px`` is none; else None."""
    if run.goal_jacobian_px is None or not frame_noise_px > 0 or analytic:
        return None
    return GoalJacobianBlend(run.goal_jacobian_px)
