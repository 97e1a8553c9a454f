"""What the calibrated baselines share: the robot's kinematic model and the hand-eye transform (not a component).

:class:`CalibratedArmConfig` holds the calibration of the arm they assume;
:class:`CalibratedJacobianEstimator` sizes the run, checks the samples and
gives the camera's pose and twist Jacobian ``cVe eJe(q)`` from that
calibration. Nothing here reads the simulation: the defaults equal the
simulated ``puma560`` robot's, so the baselines are correctly calibrated
unless told otherwise.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from uvservo.config import ComponentConfig
from uvservo.errors import SingularJacobianError
from uvservo.estimation.checks import as_vector, check_sizes
from uvservo.interfaces import JacobianEstimator
from uvservo.math.interaction import camera_jacobian
from uvservo.math.kinematics import PUMA560_DH, forward_kinematics
from uvservo.math.transforms import euler_xyz_deg, make_transform

__all__ = ["KINEMATIC_MODELS", "CalibratedArmConfig", "CalibratedJacobianEstimator"]

#: kinematic model name -> standard DH table ``(n, 4)`` ``[a, alpha, d, offset]`` (m, rad)
KINEMATIC_MODELS: dict[str, np.ndarray] = {"puma560": PUMA560_DH}

Vec3 = tuple[float, float, float]


class CalibratedArmConfig(ComponentConfig):
    """The arm's calibration a calibrated baseline assumes."""

    kinematic_model: Literal["puma560"] = Field(
        "puma560",
        description="calibration assumed: the robot's kinematic model, by name; 'puma560' is the standard DH table "
        "of Corke's Robotics Toolbox (uvservo.math.kinematics.PUMA560_DH), whose last frame is the flange",
    )
    camera_translation_m: Vec3 = Field(
        (0.0, 0.0, 0.06),
        description="calibration assumed (hand-eye): the camera centre in the flange frame, metres; default: the "
        "puma560 robot's mount",
    )
    camera_rotation_deg: Vec3 = Field(
        (0.0, 0.0, 45.0),
        description="calibration assumed (hand-eye): the camera orientation in the flange frame, scipy 'xyz' Euler "
        "angles, degrees; default: the puma560 robot's mount",
    )


class CalibratedJacobianEstimator(JacobianEstimator):
    """An analytic estimator over the configured arm calibration; subclasses give the interaction matrix.

    ``analytic = True``: the loop runs no exploratory motions for it and takes
    ``J_desired`` from it (see :class:`uvservo.interfaces.JacobianEstimator`).
    """

    analytic = True

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        self._dh = KINEMATIC_MODELS[c.kinematic_model]
        self._T_flange_cam = make_transform(euler_xyz_deg(c.camera_rotation_deg), c.camera_translation_m)
        self._n: int | None = None
        self._m: int | None = None
        self._clear()

    def _clear(self) -> None:
        """Forget the run's samples (subclasses extend it)."""
        self._q: np.ndarray | None = None
        self._s: np.ndarray | None = None

    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run with ``n_joints`` joints and ``n_features`` features; forget every sample.

        Raises ValueError when ``n_joints`` is not the kinematic model's.
        """
        n, m = check_sizes(f"{type(self).__name__}.reset", n_joints, n_features)
        joints = len(self._dh)
        if n != joints:
            raise ValueError(
                f"{type(self).__name__}.reset: the kinematic model {self.config.kinematic_model!r} has {joints} "
                f"joints, but the robot has {n}; set kinematic_model to the robot's"
            )
        self._n, self._m = n, m
        self._clear()

    def _sizes(self, where: str) -> tuple[int, int]:
        if self._n is None:
            raise RuntimeError(f"{type(self).__name__}.{where}: call reset(n_joints, n_features) first")
        return self._n, self._m

    def _check_sample(self, q, s, where: str) -> tuple[np.ndarray, np.ndarray]:
        n, m = self._sizes(where)
        where = f"{type(self).__name__}.{where}"
        return as_vector(q, n, "q", where), as_vector(s, m, "s", where)

    def _check_q(self, q, where: str) -> np.ndarray:
        n, _ = self._sizes(where)
        return as_vector(q, n, "q", f"{type(self).__name__}.{where}")

    def _last_features(self) -> np.ndarray:
        if self._s is None:
            raise SingularJacobianError(
                f"{type(self).__name__} has no features yet: its Jacobian depends on them; call update(q, s) first"
            )
        return self._s

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_base_cam (4, 4)`` at joints ``q (n,)`` rad, by the configured kinematic model and hand-eye transform."""
        return forward_kinematics(self._dh, q, T_tool=self._T_flange_cam)

    def camera_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``cVe eJe (6, n)`` at ``q (n,)`` rad: joint rates to the camera twist in the camera frame."""
        return camera_jacobian(self._dh, q, self._T_flange_cam)

    def needs_exploration(self, q: np.ndarray) -> bool:
        """Never: the Jacobian comes from the calibration."""
        self._check_q(q, "needs_exploration")
        return False

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Ignored: an analytic estimator has no measured seed (the loop never asks for one)."""

