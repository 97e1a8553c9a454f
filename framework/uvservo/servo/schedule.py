"""The goal schedule: where the loop servos to at each step (``run.path``)."""

from __future__ import annotations

import math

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

    The path is planned whole when the schedule is made: its ``t`` steps,
    virtual views and their features
    (:meth:`~uvservo.interfaces.ProjectiveFeature.view_features`), so a
    control step only looks its goal up.
    """

    def __init__(self, feature: ProjectiveFeature, initial, desired, s_desired, rc: RunConfig):
        from uvservo.math.planning import SimilarityPath

        self.path = SimilarityPath(initial, desired)
        self.dt = 1.0 / self.path.steps_for(rc.path_step_px)
        self.gate_px = rc.path_gate_px
        # t advances by dt, as a running sum, up to 1
        ts = [0.0]
        while ts[-1] < 1.0:
            ts.append(min(1.0, ts[-1] + self.dt))
        self._ts = ts
        self._views = [self.path(t) for t in ts]
        self._targets = [*feature.view_features(initial, self._views[:-1], desired), s_desired]
        self._k = 0
        self.t = 0.0
        #: whether the path has reached the goal (t = 1)
        self.done = False
        self.view = self._views[0]
        self.target = self._targets[0]
        self.last_error = np.inf

    def _farthest(self, points: np.ndarray) -> float:
        """The largest distance, px, of a point from the virtual view's (NaN when a point is missing)."""
        d = points - self.view
        # max_k sqrt(|d_k|^2) is sqrt(max_k |d_k|^2) exactly (sqrt is correctly rounded, so monotone)
        return math.sqrt(float(np.add.reduce(d * d, axis=1).max()))

    def advance(self, points: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The goal for a view with ``points (N, 2)`` and features ``s (M,)``."""
        if self.done:
            return self.target
        d = s - self.target
        error = math.sqrt(float(d.dot(d)))  # np.linalg.norm(d), without its per-call overhead
        stalled = error > 0.99 * self.last_error
        self.last_error = error
        if stalled or self._farthest(points) <= self.gate_px:
            k = self._k = self._k + 1
            self.t, self.view, self.target = self._ts[k], self._views[k], self._targets[k]
            self.done = self.t >= 1.0
            self.last_error = np.inf
        return self.target


def goal_schedule(feature: ProjectiveFeature, initial, desired, s_desired, rc: RunConfig):
    """The schedule ``run.path`` names."""
    if rc.path == "none":
        return FixedGoal(s_desired)
    return PathGoal(feature, initial, desired, s_desired, rc)
