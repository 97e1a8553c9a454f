"""The goal schedule: where the loop servos to at each step (``run.path``)."""

from __future__ import annotations

import numpy as np

from uvservo.config import RunConfig
from uvservo.interfaces import ProjectiveFeature

__all__ = ["FixedGoal", "PathGoal", "goal_schedule"]


class FixedGoal:
    """Servo straight to ``s_desired``: the paper's law (``run.path = "none"``)."""

    t = 1.0
    done = True

    def __init__(self, s_desired: np.ndarray):
        self.target = s_desired

    def advance(self, points: np.ndarray, s: np.ndarray) -> np.ndarray:
        return self.target


class PathGoal:
    """Intermediate goals along an image-space path (``run.path = "image-spiral"``).

    The goal is the feature vector of the virtual view ``x(t)``; ``t``
    advances by one step once every current point is within
    ``run.path_gate_px`` of the virtual view's, or once the error to the
    goal stops falling (a virtual view need not be exactly reachable); at
    ``t = 1`` the goal is ``s_desired`` itself.
    """

    def __init__(self, feature: ProjectiveFeature, initial, desired, s_desired, rc: RunConfig):
        from uvservo.math.planning import SimilarityPath

        self.feature, self.initial, self.desired, self.s_desired = feature, initial, desired, s_desired
        self.path = SimilarityPath(initial, desired)
        self.dt = 1.0 / self.path.steps_for(rc.path_step_px)
        self.gate_px = rc.path_gate_px
        self.t = 0.0
        self.view = self.path(0.0)
        self.target = self._features()
        self.last_error = np.inf

    @property
    def done(self) -> bool:
        return self.t >= 1.0

    def _features(self) -> np.ndarray:
        if self.done:
            return self.s_desired
        return self.feature.compute(self.initial, self.view, self.desired)

    def advance(self, points: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The goal for a view with ``points (N, 2)`` and features ``s (M,)``."""
        if self.done:
            return self.target
        error = float(np.linalg.norm(s - self.target))
        stalled = error > 0.99 * self.last_error
        self.last_error = error
        if stalled or float(np.max(np.linalg.norm(points - self.view, axis=1))) <= self.gate_px:
            self.t = min(1.0, self.t + self.dt)
            self.view = self.path(self.t)
            self.target = self._features()
            self.last_error = np.inf
        return self.target


def goal_schedule(feature: ProjectiveFeature, initial, desired, s_desired, rc: RunConfig):
    """The schedule ``run.path`` names."""
    if rc.path == "none":
        return FixedGoal(s_desired)
    return PathGoal(feature, initial, desired, s_desired, rc)
