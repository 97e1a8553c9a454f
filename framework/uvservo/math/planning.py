"""Image-space paths from the initial to the desired view.

For large motions the feature error at the start lies mostly outside the
range of the Jacobian, so the first steps of a Jacobian-based law are
decided by a small, noise-sensitive projection. Servoing instead on a
sequence of nearby intermediate goals keeps every step local. The goals are
*virtual views*: the initial image carried to the desired one by an
interpolated 2D similarity (rotation about the image's centroid, scale,
translation) plus a linearly growing residual. A rotation about the optical
axis with an approach (the paper's experiments E and F) is, to first order,
exactly such a similarity. Only image points are used, no calibration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Similarity2D", "fit_similarity_2d", "SimilarityPath"]


@dataclass(frozen=True)
class Similarity2D:
    """``y = scale * R(angle) (x - centre_from) + centre_to``."""

    angle_rad: float
    scale: float
    centre_from: np.ndarray
    centre_to: np.ndarray

    def apply(self, x: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        R = np.array([[c, -s], [s, c]])
        return self.scale * (x - self.centre_from) @ R.T + self.centre_to


def fit_similarity_2d(x: np.ndarray, y: np.ndarray) -> Similarity2D:
    """Least-squares similarity mapping points ``x (N, 2)`` to ``y (N, 2)`` (Umeyama).

    The angle is in (-pi, pi].
    """
    cx, cy = x.mean(axis=0), y.mean(axis=0)
    a, b = x - cx, y - cy
    dot = float(np.sum(a * b))
    cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    angle = float(np.arctan2(cross, dot))
    var = float(np.sum(a * a))
    scale = float(np.hypot(dot, cross) / var) if var > 0 else 1.0
    return Similarity2D(angle, scale, cx, cy)


class SimilarityPath:
    """Virtual views ``x(t)``, ``t`` in [0, 1], from ``initial`` to ``desired`` (N, 2).

    Where the least-squares similarity between the views has a fixed point
    (the principal point, for a rotation about the optical axis and an
    approach along it), every point moves on a spiral about it: its polar
    angle turns by the similarity's angle plus its own small correction and
    its log-radius changes linearly, so each point keeps its own scale
    change (its own depth). Otherwise points move on straight lines.
    ``x(0) = initial`` and ``x(1) = desired`` exactly.
    """

    def __init__(self, initial: np.ndarray, desired: np.ndarray):
        self.initial = np.asarray(initial, dtype=float)
        self.desired = np.asarray(desired, dtype=float)
        sim = self.similarity = fit_similarity_2d(self.initial, self.desired)
        # fixed point p of y = s R (x - c_i) + c_d: (I - s R) p = c_d - s R c_i
        c, sn = np.cos(sim.angle_rad), np.sin(sim.angle_rad)
        sR = sim.scale * np.array([[c, -sn], [sn, c]])
        self.pivot = None
        if abs(1.0 - sim.scale * np.exp(1j * sim.angle_rad)) > 0.1:
            pivot = np.linalg.solve(np.eye(2) - sR, sim.centre_to - sR @ sim.centre_from)
            a = self.initial - pivot
            b = self.desired - pivot
            r_a = np.linalg.norm(a, axis=1)
            r_b = np.linalg.norm(b, axis=1)
            if np.all(r_a > 1e-6) and np.all(r_b > 1e-6):
                self.pivot = pivot
                phi_a = np.arctan2(a[:, 1], a[:, 0])
                turn = np.arctan2(b[:, 1], b[:, 0]) - phi_a - sim.angle_rad
                turn = (turn + np.pi) % (2.0 * np.pi) - np.pi  # the branch nearest the common angle
                self._phi = phi_a
                self._turn = sim.angle_rad + turn
                self._log_r = np.log(r_a)
                self._log_ratio = np.log(r_b / r_a)

    def __call__(self, t: float) -> np.ndarray:
        if self.pivot is None:
            return (1.0 - t) * self.initial + t * self.desired
        phi = self._phi + t * self._turn
        r = np.exp(self._log_r + t * self._log_ratio)
        return self.pivot + np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)

    def steps_for(self, step_px: float, samples: int = 200) -> int:
        """Number of equal steps in ``t`` so that no point moves more than ``step_px`` per step."""
        ts = np.linspace(0.0, 1.0, samples + 1)
        views = np.array([self(t) for t in ts])
        longest = float(np.max(np.sum(np.linalg.norm(np.diff(views, axis=0), axis=2), axis=0)))
        return max(1, int(np.ceil(longest / step_px)))
