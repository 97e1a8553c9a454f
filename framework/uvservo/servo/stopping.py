"""When a servo run stops: converged, diverged or out of iterations."""

from __future__ import annotations

from collections import deque

import numpy as np

from uvservo.config import RunConfig

from .noise import robust_mean

__all__ = ["StopRules"]


class StopRules:
    """The loop's stop rules, fed once per observed step.

    Converged: every point of the (robust) mean of the last ``settle_steps`` views
    within ``tolerance_px`` of its goal, with the goal schedule at its end
    (both resolved from the measured noise unless ``run`` sets them).
    Diverged: the feature error beyond ``run.diverge_factor`` times its first
    value. ``max_iterations``: after ``run.max_iterations`` commands.
    """

    def __init__(self, run: RunConfig, tolerance_px: float, settle_steps: int):
        self.run, self.tolerance_px, self.settle_steps = run, tolerance_px, settle_steps
        self.reset()

    def reset(self) -> None:
        self.views: deque[np.ndarray] = deque(maxlen=self.settle_steps)
        self.e0: float | None = None

    def check(self, k: int, feature_error: float, points: np.ndarray, desired: np.ndarray, at_goal: bool) -> tuple[str, str] | None:
        """``(status, reason)`` when step ``k`` with ``points (N, 2)`` ends the run, else None."""
        rc = self.run
        if self.e0 is None:
            self.e0 = feature_error
        self.views.append(points)
        # a robust mean: a wrong correspondence in one of the views does not count
        view = points if self.settle_steps == 1 else robust_mean(np.asarray(self.views))
        d = view - desired
        image_error_px = float(np.sqrt(np.einsum("ij,ij->i", d, d).max()))
        self.image_error_px = image_error_px
        if at_goal and len(self.views) == self.settle_steps and image_error_px <= self.tolerance_px:
            views = "" if self.settle_steps == 1 else f" (mean of the last {self.settle_steps} views)"
            return "converged", f"image error {image_error_px:.3g} px{views} <= {self.tolerance_px:.3g} px"
        if feature_error > rc.diverge_factor * max(self.e0, 1e-300):
            return "diverged", f"feature error {feature_error:.3g} exceeds {rc.diverge_factor} x its initial {self.e0:.3g}"
        if k >= rc.max_iterations:
            return "max_iterations", f"not converged after {rc.max_iterations} iterations (image error {image_error_px:.3g} px)"
        return None
