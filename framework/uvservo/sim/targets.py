"""The target of a scenario: marker points, or a tag target, and where it stands in the initial camera's view.

A tag target's geometry (its faces, textures and corner points) is the
built-in plugins' (:mod:`uvservo_plugins._pybullet_tags`): it is imported here
on use, only when a scenario asks for a tag target, so that the simulation
and everything below it load no plugin otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from uvservo.config import ScenarioConfig
from uvservo.errors import ConfigError
from uvservo.math.scenario import target_points
from uvservo.math.transforms import transform_points

from .interfaces import Scene

__all__ = ["ScenarioTarget", "scenario_target", "spread_first"]


@dataclass(frozen=True)
class ScenarioTarget:
    """A rigid target in its own frame and its pose in the initial camera's frame.

    Attributes
    ----------
    points : (N, 3) array
        The target's points in its frame, metres.
    ids : (N,) int array or None
        Their ids (None: ``0 .. N-1``).
    tags : object or None
        The tag target the points are the corners of (None: marker points).
    T_cam0_target : (4, 4) array
        The target's pose in the initial camera frame (the identity for
        markers, whose points are given in that frame).
    """

    points: np.ndarray
    ids: np.ndarray | None
    tags: Any
    T_cam0_target: np.ndarray

    @property
    def centroid(self) -> np.ndarray:
        """``(3,)`` the centroid of the points in the target's frame, metres."""
        return self.points.mean(axis=0)

    def scene(self, T_world_target: np.ndarray) -> Scene:
        """The scene of the target placed at ``T_world_target (4, 4)``."""
        T = np.asarray(T_world_target, dtype=float)
        return Scene(transform_points(T, self.points), self.ids, tags=self.tags, T_world_target=T)


def scenario_target(scenario: ScenarioConfig) -> ScenarioTarget:
    """The target of ``scenario``: ``points_m`` for "markers", else the tag target it names.

    A tag target is built with ``scenario.target_params`` and placed with its
    points' centroid ``scenario.target_distance_m`` straight ahead of the
    initial camera, turned by ``scenario.target_turn_deg`` about it.

    Raises
    ------
    ConfigError
        The tag target's parameters are not its builder's, or out of range.
    """
    if scenario.target == "markers":
        return ScenarioTarget(target_points(scenario.points_m), None, None, np.eye(4))
    from uvservo_plugins._pybullet_tags import facing_pose, make_tag_target

    try:
        tags = make_tag_target(scenario.target, **dict(scenario.target_params))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"scenario.target_params of {scenario.target!r}: {exc}") from None
    T_cam0_target = facing_pose(tags, scenario.target_distance_m, scenario.target_turn_deg)
    points, ids = np.asarray(tags.points, dtype=float), np.asarray(tags.ids, dtype=int)
    order = spread_first(points)
    return ScenarioTarget(points[order], ids[order], tags, T_cam0_target)


def spread_first(points: np.ndarray, count: int = 6) -> np.ndarray:
    """``(N,)`` an order of ``points (N, 3)`` whose first ``count`` points are spread in space, the rest as given.

    The first points are chosen greedily: the two farthest apart, then each
    one that keeps the smallest triangle (and, from the fourth on, the
    smallest tetrahedron) of those chosen largest. A tag target lists its
    corners tag by tag, and the first six points, which the six-point solver
    of a projective frame uses, would otherwise be one tag's coplanar
    corners and two collinear ones; an image camera and the ``apriltag``
    extractor give the points in the scene's order.
    """
    P = np.asarray(points, dtype=float)
    n = len(P)
    if n <= 2:
        return np.arange(n)
    count = min(count, n)
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    chosen = [int(min(i, j)), int(max(i, j))]
    scale = float(d.max())
    while len(chosen) < count:
        best, best_score = None, -1.0
        for k in range(n):
            if k in chosen:
                continue
            score = np.inf
            for a in range(len(chosen)):
                for b in range(a + 1, len(chosen)):
                    area = np.linalg.norm(np.cross(P[chosen[a]] - P[k], P[chosen[b]] - P[k])) / scale**2
                    score = min(score, area)
                    for c in range(b + 1, len(chosen)):
                        volume = abs(np.linalg.det(np.stack([P[chosen[x]] - P[k] for x in (a, b, c)]))) / scale**3
                        score = min(score, volume)
            if score > best_score + 1e-12:
                best, best_score = k, score
        chosen.append(best)
    rest = [k for k in range(n) if k not in chosen]
    return np.array(chosen + rest, dtype=int)
