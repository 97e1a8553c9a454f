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
        # read once: they do not change during a run
        self._diverge_factor, self._max_iterations = run.diverge_factor, run.max_iterations
        self.reset()

    def reset(self) -> None:
        self.views: deque[np.ndarray] = deque(maxlen=self.settle_steps)
        self.e0: float | None = None
        self._desired: np.ndarray | None = None
        self._image_error_px: float | None = None

    @property
    def image_error_px(self) -> float:
        """Largest distance, px, of a point of the (robust mean of the last ``settle_steps``) views from its goal.

        Computed when first asked for at a step: the rules need it only at the
        end of the goal schedule and at the last iteration.
        """
        if self._image_error_px is None:
            if not self.views:
                return float("nan")
            # a robust mean: a wrong correspondence in one of the views does not count
            view = self.views[-1] if self.settle_steps == 1 else robust_mean(np.asarray(self.views))
            d = view - self._desired
            self._image_error_px = float(np.sqrt(np.einsum("ij,ij->i", d, d).max()))
        return self._image_error_px

    def check(self, k: int, feature_error: float, points: np.ndarray, desired: np.ndarray, at_goal: bool) -> tuple[str, str] | None:
        """``(status, reason)`` when step ``k`` with ``points (N, 2)`` ends the run, else None."""
        if self.e0 is None:
            self.e0 = feature_error
        self.views.append(points)
        self._desired, self._image_error_px = desired, None
        if at_goal and len(self.views) == self.settle_steps and self.image_error_px <= self.tolerance_px:
            views = "" if self.settle_steps == 1 else f" (mean of the last {self.settle_steps} views)"
            return "converged", f"image error {self.image_error_px:.3g} px{views} <= {self.tolerance_px:.3g} px"
        if feature_error > self._diverge_factor * max(self.e0, 1e-300):
            return "diverged", (
                f"feature error {feature_error:.3g} exceeds {self._diverge_factor} x its initial {self.e0:.3g}"
            )
        if k >= self._max_iterations:
            return "max_iterations", (
                f"not converged after {self._max_iterations} iterations (image error {self.image_error_px:.3g} px)"
            )
        return None
