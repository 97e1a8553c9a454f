"""A free-flying camera: six joints that are the camera's own pose.

Joints ``q = [x, y, z, rx, ry, rz]``: the camera centre in metres and a
rotation vector in radians, both relative to the start pose. A baseline for
comparing features and estimators without arm kinematics.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field
from scipy.spatial.transform import Rotation

from uvservo.config import ComponentConfig
from uvservo.errors import JointLimitError, UnreachableError
from uvservo.math.transforms import make_transform

from ._joint_state import JointStateRobot

__all__ = ["FreeCameraRobot", "FreeCameraRobotConfig"]


class FreeCameraRobotConfig(ComponentConfig):
    translation_limit_m: float = Field(3.0, gt=0, description="|x|, |y|, |z| bound")
    rotation_limit_rad: float = Field(np.pi, gt=0, le=np.pi, description="|rx|, |ry|, |rz| bound")


def _pose(q: np.ndarray) -> np.ndarray:
    return make_transform(Rotation.from_rotvec(q[3:]).as_matrix(), q[:3])


class FreeCameraRobot(JointStateRobot):
    """Six-DOF camera moved directly in its pose parameters."""

    Config = FreeCameraRobotConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        lim = np.array([c.translation_limit_m] * 3 + [c.rotation_limit_rad] * 3)
        self._init_joints(np.stack([-lim, lim], axis=1), np.zeros(6))

    def _check(self, q: np.ndarray, what: str) -> None:
        out = np.flatnonzero((q < self._limits[:, 0]) | (q > self._limits[:, 1]))
        if out.size:
            j = int(out[0])
            raise JointLimitError(
                f"{what} takes joint {j} to {q[j]:.4g}, outside [{self._limits[j, 0]:.4g}, {self._limits[j, 1]:.4g}]"
            )

    def reset(self, q) -> None:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be a finite (6,) vector, got {q!r}")
        self._check(q, "reset")
        self._q = q.copy()

    def apply_velocity(self, qdot, dt: float) -> None:
        qdot = np.asarray(qdot, dtype=float)
        if qdot.shape != (6,):
            raise ValueError(f"qdot must have shape (6,), got {qdot.shape}")
        if not np.all(np.isfinite(qdot)):
            raise ValueError(f"qdot must be finite, got {qdot}")
        q = self._q + qdot * dt
        self._check(q, "the command")
        self._q = q

    def camera_pose(self) -> np.ndarray:
        return _pose(self._q)

    def inverse_kinematics(self, T_world_cam, q_seed) -> np.ndarray:
        T = np.asarray(T_world_cam, dtype=float)
        q = np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_rotvec()])
        try:
            self._check(q, "the goal")
        except JointLimitError as err:
            raise UnreachableError(str(err)) from None
        return q
