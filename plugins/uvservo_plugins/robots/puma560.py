"""A kinematically simulated Unimation PUMA 560 with an eye-in-hand camera.

The paper's set-up (eye-in-hand PUMA 560, Robotics Toolbox DH model): joint
velocities are integrated exactly, ``q += qdot * dt``; there are no dynamics.
The camera is mounted on the flange (the wrist centre of the DH model) by
``T_flange_cam``; its z axis is the optical axis, x right, y down.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from uvservo.config import ComponentConfig
from uvservo.math.dh import DHChain
from uvservo.math.ik import inverse_kinematics
from uvservo.math.puma560 import PUMA560_DH, PUMA560_JOINT_LIMITS_RAD
from uvservo.math.transforms import euler_xyz_deg, make_transform

from ._joint_state import JointStateRobot, finite_fields

__all__ = ["Puma560RobotConfig", "Puma560Robot", "DEFAULT_Q_START_RAD"]

#: Default start, radians; in degrees [0, 45, -185, -20, -60, 0]. A variant of
#: the Robotics Toolbox "table-top" pose qn = [0, 45, 180, 0, 45, 0] deg:
#: elbow up with the forearm about 90 deg to the upper arm (q3 = -185 deg is
#: qn's 180 written inside the q3 limits), wrist bent 60 deg (half way to
#: the +-100 deg stop, far from the q5 = 0 wrist singularity), joint 6 at the
#: centre of its +-266 deg range so a roll of +-180 deg either way fits. The
#: camera looks forward and down (65 deg below horizontal) onto a target
#: about 1 m ahead, i.e. about 1 m below the shoulder.
DEFAULT_Q_START_RAD: tuple[float, ...] = tuple(math.radians(v) for v in (0.0, 45.0, -185.0, -20.0, -60.0, 0.0))

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class Puma560RobotConfig(ComponentConfig):
    """Configuration of :class:`Puma560Robot`.

    The defaults are chosen together: the camera sits 6 cm out along joint
    6's axis and looks along it (mount = a roll about that axis only), so a
    rotation about the optical axis is joint 6 alone, which has +-266 deg. The
    45 deg mount roll and the start were picked by a search over start
    configurations for the best worst case, over the start and the desired
    poses of the paper's motions B-F (target about 1 m ahead), of the joint
    limit margin, the smallest singular value of the camera Jacobian and
    ``|sin q5|``: every one of those poses keeps at least 36 deg from every
    joint limit and a smallest singular value of at least 0.15.
    """

    q_start_rad: Vec6 = Field(DEFAULT_Q_START_RAD, description="joint positions a run starts from, rad")
    camera_translation_m: Vec3 = Field(
        (0.0, 0.0, 0.06), description="camera centre in the flange frame, metres"
    )
    camera_rotation_deg: Vec3 = Field(
        (0.0, 0.0, 45.0),
        description="camera orientation in the flange frame, scipy 'xyz' Euler angles, degrees",
    )
    joint_limits_deg: tuple[tuple[float, float], ...] | None = Field(
        None, description="(6, 2) lower and upper joint limits, degrees; default: the Robotics Toolbox qlim"
    )
    ik: Literal["numeric", "closed-form"] = Field(
        "numeric",
        description="inverse kinematics of the simulation's set-up: 'numeric', a solve per step of the pose "
        "path; 'closed-form', the PUMA 560's closed-form solutions along it, about 5 times faster and the same "
        "branch, within ~1e-13 rad (which a run's trajectory can amplify into a step more or less)",
    )

    _finite = finite_fields("q_start_rad", "camera_translation_m", "camera_rotation_deg")

    @field_validator("joint_limits_deg")
    @classmethod
    def _check_limits(cls, value):
        if value is None:
            return value
        if len(value) != 6 or any(len(row) != 2 for row in value):
            raise ValueError(f"expected 6 (lower, upper) pairs in degrees, got {value}")
        for k, (lo, hi) in enumerate(value, start=1):
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"joint {k}: expected finite lower < upper, got ({lo}, {hi})")
        return value

    @model_validator(mode="after")
    def _start_within_limits(self):
        lim = _limits_rad(self.joint_limits_deg)
        for k, (v, (lo, hi)) in enumerate(zip(self.q_start_rad, lim), start=1):
            if not lo <= v <= hi:
                raise ValueError(
                    f"q_start_rad: joint {k} is {math.degrees(v):.2f} deg, outside its limits "
                    f"[{math.degrees(lo):.2f}, {math.degrees(hi):.2f}] deg"
                )
        return self


def _limits_rad(joint_limits_deg) -> np.ndarray:
    if joint_limits_deg is None:
        return np.array(PUMA560_JOINT_LIMITS_RAD)
    return np.radians(np.asarray(joint_limits_deg, dtype=float))


class Puma560Robot(JointStateRobot):
    """Eye-in-hand PUMA 560, kinematic simulation.

    A :class:`~uvservo.interfaces.Robot` (joint angles, velocity commands)
    and a :class:`~uvservo.sim.SimulatedRobot` (camera pose, IK, placing).

    World frame = the DH base frame (origin on the shoulder, z up). Starts at
    ``config.q_start_rad``.
    """

    Config = Puma560RobotConfig

    def __init__(self, config: Puma560RobotConfig | None = None, **params):
        super().__init__(config, **params)
        cfg = self.config
        self._dh = np.array(PUMA560_DH)
        self._init_joints(_limits_rad(cfg.joint_limits_deg), np.array(cfg.q_start_rad, dtype=float))
        self._T_flange_cam = make_transform(euler_xyz_deg(cfg.camera_rotation_deg), cfg.camera_translation_m)
        self._chain = DHChain(self._dh, self._T_flange_cam)

    # ------------------------------------------------------------ the camera mount

    @property
    def T_flange_cam(self) -> np.ndarray:
        """``(4, 4)`` camera pose in the flange (last DH) frame."""
        return self._T_flange_cam.copy()

    # ------------------------------------------------------------ motion

    def reset(self, q: np.ndarray) -> None:
        """Move instantly to ``q (6,)`` radians.

        Raises ValueError for a wrong shape or non-finite values and
        :class:`~uvservo.errors.JointLimitError` outside the joint limits.
        """
        self._reset_joints(q)

    def apply_velocity(self, qdot: np.ndarray, dt: float) -> None:
        """Integrate ``q += qdot * dt``; ``qdot (6,)`` rad/s, ``dt`` seconds.

        Raises ValueError for a wrong shape, non-finite values or a negative
        ``dt``, and :class:`~uvservo.errors.JointLimitError`, without moving,
        when the step would leave the joint limits.
        """
        self._q = self._step(qdot, dt)[2]

    # ------------------------------------------------------------ kinematics

    def camera_pose(self) -> np.ndarray:
        """``(4, 4)`` true camera pose ``T_world_cam`` (simulation ground truth)."""
        return self._chain.pose(self._q)

    def inverse_kinematics(self, T_world_cam: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        """Joints ``(6,)`` radians that put the camera at ``T_world_cam (4, 4)``.

        Follows the straight pose path from the seed's camera pose, so the
        result is the branch continuous with ``q_seed (6,)``. Raises
        :class:`~uvservo.errors.UnreachableError` when no solution within the
        joint limits is found.
        """
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"T_world_cam must have shape (4, 4), got shape {T.shape}")
        q_seed = self._joint_vector(q_seed, "q_seed")
        return inverse_kinematics(
            self._dh, T, q_seed, self._limits, T_tool=self._T_flange_cam, closed_form=self.config.ik == "closed-form"
        )
