"""When a servo run stops: converged, diverged or out of iterations."""

from __future__ import annotations

from uvservo.config import RunConfig

__all__ = ["StopRules"]


class StopRules:
    """The loop's stop rules, fed once per observed step.

    Converged: every point within ``run.tolerance_px`` of its goal for
    ``run.settle_steps`` consecutive steps, with the goal schedule at its
    end. Diverged: the feature error beyond ``run.diverge_factor`` times its
    first value. ``max_iterations``: after ``run.max_iterations`` commands.
    """

    def __init__(self, run: RunConfig):
        self.run = run
        self.reset()

    def reset(self) -> None:
        self.within = 0
        self.e0: float | None = None

    def check(self, k: int, feature_error: float, image_error_px: float, at_goal: bool) -> tuple[str, str] | None:
        """``(status, reason)`` when step ``k`` ends the run, else None."""
        rc = self.run
        if self.e0 is None:
            self.e0 = feature_error
        self.within = self.within + 1 if image_error_px <= rc.tolerance_px and at_goal else 0
        if self.within >= rc.settle_steps:
            return "converged", f"image error {image_error_px:.3g} px <= {rc.tolerance_px} px"
        if feature_error > rc.diverge_factor * max(self.e0, 1e-300):
            return "diverged", f"feature error {feature_error:.3g} exceeds {rc.diverge_factor} x its initial {self.e0:.3g}"
        if k >= rc.max_iterations:
            return "max_iterations", f"not converged after {rc.max_iterations} iterations (image error {image_error_px:.3g} px)"
        return None
