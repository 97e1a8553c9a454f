"""Evaluation of a simulated run against ground truth: pose errors, retreat, the camera's path length.

Eye-to-hand, the same figures are the carried target's: its centroid's position error and its rotation
error against its goal pose, its retreat from the fixed camera, its centroid's path.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from uvservo.math.transforms import pose_error
from uvservo.record import ServoRecord, _finite_or_none

__all__ = ["GroundTruth", "RunRecord", "max_retreat", "path_length_m"]


@dataclass
class GroundTruth:
    """What the simulation knows and the loop never sees.

    ``T_world_cam``: the true camera pose ``(4, 4)`` at every observed step;
    ``T_world_cam_desired``: the goal pose; ``target_world (N, 3)``: the
    target points, metres (at the start, for a carried target).

    Eye-to-hand (``mount``), the camera stands still and the robot carries
    the target: ``T_world_target`` is its true pose ``(4, 4)`` at every
    observed step, ``T_world_target_desired`` its goal, and ``target_local
    (N, 3)`` its points in its own frame; the run is then judged by the
    target's pose, not the camera's.
    """

    T_world_cam: list[np.ndarray] = field(default_factory=list)
    T_world_cam_desired: np.ndarray | None = None
    target_world: np.ndarray | None = None
    mount: str = "eye-in-hand"
    T_world_target: list[np.ndarray] = field(default_factory=list)
    T_world_target_desired: np.ndarray | None = None
    target_local: np.ndarray | None = None

    @property
    def carried(self) -> bool:
        """Whether the robot carries the target (eye-to-hand)."""
        return self.mount == "eye-to-hand"

    def arrays(self) -> dict[str, np.ndarray]:
        """Ground-truth arrays, each key prefixed ``true_``; size 0 where the run did not reach them.

        Eye-to-hand adds ``true_T_world_target (K, 4, 4)``, ``true_T_world_target_desired (4, 4)`` and
        ``true_target_local (N, 3)``.
        """
        N = len(self.target_world) if self.target_world is not None else 0
        out = {
            "true_T_world_cam": np.asarray(self.T_world_cam, dtype=float).reshape(-1, 4, 4),
            "true_T_world_cam_desired": (
                np.asarray(self.T_world_cam_desired, dtype=float) if self.T_world_cam_desired is not None else np.empty((0, 4, 4))
            ),
            "true_target_world": np.asarray(self.target_world, dtype=float).reshape(N, 3) if N else np.empty((0, 3)),
        }
        if self.carried:
            out["true_T_world_target"] = np.asarray(self.T_world_target, dtype=float).reshape(-1, 4, 4)
            out["true_T_world_target_desired"] = (
                np.asarray(self.T_world_target_desired, dtype=float)
                if self.T_world_target_desired is not None
                else np.empty((0, 4, 4))
            )
            out["true_target_local"] = (
                np.asarray(self.target_local, dtype=float).reshape(-1, 3) if self.target_local is not None else np.empty((0, 3))
            )
        return out

    def _at_centroid(self, T_world_target) -> np.ndarray:
        """``(..., 4, 4)`` the frame at the carried target's centroid, with the target's orientation."""
        T = np.array(T_world_target, dtype=float)
        T[..., :3, 3] = T[..., :3, 3] + T[..., :3, :3] @ self.target_local.mean(axis=0)
        return T

    def target_pose_errors(self) -> tuple[float, float]:
        """Eye-to-hand: the carried target's final position error (its centroid, m) and rotation error (deg)."""
        if not self.T_world_target or self.T_world_target_desired is None or self.target_local is None:
            return float("nan"), float("nan")
        return pose_error(self._at_centroid(self.T_world_target[-1]), self._at_centroid(self.T_world_target_desired))

    def camera_in_target(self) -> tuple[list[np.ndarray], np.ndarray]:
        """Eye-to-hand: the camera's poses in the carried target's frame at every step, and at the goal."""
        T_cam = self.T_world_cam_desired
        steps = [np.linalg.solve(T, T_cam) for T in self.T_world_target]
        return steps, np.linalg.solve(self.T_world_target_desired, T_cam)


def max_retreat(T_world_cam: list[np.ndarray], T_world_cam_desired: np.ndarray, target_world: np.ndarray) -> float:
    """How far the camera centre got from the target centroid beyond the larger of its start and goal distances (0 if never)."""
    c = target_world.mean(axis=0)
    d = np.linalg.norm(np.asarray(T_world_cam)[:, :3, 3] - c, axis=1)
    bound = max(d[0], float(np.linalg.norm(T_world_cam_desired[:3, 3] - c)))
    return float(max(0.0, d.max() - bound))


def path_length_m(T_world_cam) -> float:
    """Length of the camera centre's path, metres, from poses ``(K, 4, 4)`` (0 for fewer than two)."""
    T = np.asarray(T_world_cam, dtype=float).reshape(-1, 4, 4)
    if len(T) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)))


@dataclass(repr=False)
class RunRecord(ServoRecord):
    """A simulated run: the loop's record, and beside it the simulation's ground truth.

    Built after the fact (:meth:`merge`): the loop writes a
    :class:`~uvservo.record.ServoRecord`, which has no place for truth, and
    the simulation keeps the truth in its own :class:`GroundTruth`.
    """

    truth: GroundTruth = field(default_factory=GroundTruth)

    @classmethod
    def merge(cls, loop: ServoRecord, truth: GroundTruth, config: dict[str, Any] | None = None) -> "RunRecord":
        """The loop's record ``loop`` (its lists shared, not copied) with ``truth`` beside it; ``config``
        replaces the loop's when given."""
        values = {f.name: getattr(loop, f.name) for f in fields(ServoRecord)}
        if config is not None:
            values["config"] = config
        return cls(**values, truth=truth)

    # ground truth, read through
    @property
    def T_world_cam(self) -> list[np.ndarray]:
        return self.truth.T_world_cam

    @property
    def T_world_cam_desired(self) -> np.ndarray | None:
        return self.truth.T_world_cam_desired

    @property
    def target_world(self) -> np.ndarray | None:
        return self.truth.target_world

    def _final_pose_errors(self) -> tuple[float, float]:
        t = self.truth
        if t.carried:
            return t.target_pose_errors()
        if not t.T_world_cam or t.T_world_cam_desired is None:
            return float("nan"), float("nan")
        return pose_error(t.T_world_cam[-1], t.T_world_cam_desired)

    @property
    def final_position_error_m(self) -> float:
        return self._final_pose_errors()[0]

    @property
    def final_rotation_error_deg(self) -> float:
        return self._final_pose_errors()[1]

    @property
    def max_retreat_m(self) -> float:
        """How far the camera got from the target beyond the larger of its start and goal distances, metres
        (eye-to-hand: the carried target from the fixed camera, measured in the target's frame)."""
        t = self.truth
        if t.carried:
            if not t.T_world_target or t.T_world_target_desired is None or t.T_world_cam_desired is None:
                return float("nan")
            steps, desired = t.camera_in_target()
            return max_retreat(steps, desired, t.target_local)
        if not t.T_world_cam or t.target_world is None or t.T_world_cam_desired is None:
            return float("nan")
        return max_retreat(t.T_world_cam, t.T_world_cam_desired, t.target_world)

    @property
    def path_length_m(self) -> float:
        """Length of the true camera centre's path over the observed steps, metres (eye-to-hand: the carried
        target centroid's path)."""
        t = self.truth
        if t.carried:
            return path_length_m(t._at_centroid(t.T_world_target)) if t.T_world_target else 0.0
        return path_length_m(t.T_world_cam)

    def summary(self) -> dict[str, Any]:
        """The loop's summary and the simulation's evaluation (``final_*_error``, ``max_retreat_m``, ``path_length_m``)."""
        out = super().summary()
        config = out.pop("config")
        position_m, rotation_deg = self._final_pose_errors()
        out.update(
            _finite_or_none(
                {
                    "final_position_error_m": position_m,
                    "final_rotation_error_deg": rotation_deg,
                    "max_retreat_m": self.max_retreat_m,
                    "path_length_m": self.path_length_m,
                }
            )
        )
        if self.truth.carried:
            # eye-to-hand: the camera stands still, and the errors, retreat and path are the carried target's
            out["mount"] = "eye-to-hand"
            out["pose_errors_of"] = "target"
        out["config"] = config
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return {**super().arrays(), **self.truth.arrays()}
