"""How a run ends once a stop rule says so: where it stands, or at the mean of the poses the test averaged.

With noise that changes between frames the robot jitters about the goal.
Converged, it ends at the mean of the poses of the views the convergence
test averaged: the mean view is seen from there, to first order, and the
mean is a convex combination of poses visited, so within the joint limits.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .noise import Settings

__all__ = ["Ending", "MeanPoseEnding", "ending_for"]


class Ending:
    """End where the robot stands: the step a stop rule fires on sends no command."""

    def observe(self, q: np.ndarray) -> None:
        """Note the joints ``q (n,)`` of an observed step (before the stop rules see it)."""

    def final_command(self, ended: tuple[str, str], q: np.ndarray, dt: float) -> tuple[np.ndarray, tuple[str, str]] | None:
        """For a run the stop rules end with ``(status, reason)`` at ``q (n,)``: None to end now, or a last
        command ``qdot (n,)`` rad/s for ``dt`` s and the ``(status, reason)`` to end with at the next step."""
        return None


class MeanPoseEnding(Ending):
    """Converged, one last command to the mean of the last ``steps`` poses; other endings as :class:`Ending`."""

    def __init__(self, steps: int):
        self.steps = steps
        self._recent: deque[np.ndarray] = deque(maxlen=steps)

    def observe(self, q: np.ndarray) -> None:
        self._recent.append(q)

    def final_command(self, ended, q, dt):
        status, reason = ended
        if status != "converged":
            return None
        qdot = (np.mean(self._recent, axis=0) - q) / dt
        return qdot, (status, f"{reason}; ended at the mean of their {self.steps} poses")


def ending_for(settings: Settings) -> Ending:
    """:class:`MeanPoseEnding` over the convergence test's views with noise that changes between frames
    (and more than one view), else :class:`Ending`."""
    steps = settings.settle_steps if settings.frame_noise_px > 0 else 1
    return MeanPoseEnding(steps) if steps > 1 else Ending()
