"""What the calibrated baselines share: the robot's kinematic model and the hand-eye transform (not a component).

:class:`CalibratedArmConfig` holds the calibration of the arm they assume: a
kinematic model (the PUMA 560's DH table, or the chain of a URDF between two
of its links, both :class:`uvservo.math.kinematic_model.KinematicModel`) and
the camera's mount on its flange. :class:`CalibratedJacobianEstimator` sizes
the run, checks the samples and gives the camera's pose and twist Jacobian
``cVe eJe(q)`` from that calibration. Nothing here reads the simulation: the
defaults equal the simulated ``puma560`` robot's, so the baselines are
correctly calibrated unless told otherwise.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from uvservo.config import ComponentConfig
from uvservo.errors import SingularJacobianError
from uvservo.math.interaction import twist_transform
from uvservo.math.kinematic_model import KinematicModel
from uvservo.math.puma560 import puma560_model
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo.math.urdf import UrdfChain

from ._base import RunSizedJacobianEstimator

__all__ = ["CalibratedArmConfig", "CalibratedJacobianEstimator", "kinematic_model"]

Vec3 = tuple[float, float, float]

#: the fields that describe a URDF chain
_URDF_FIELDS = ("urdf", "base_link", "ee_link")


@lru_cache(maxsize=16)
def _urdf_chain(urdf: str, base_link: str | None, ee_link: str | None) -> UrdfChain:
    return UrdfChain(urdf, base_link, ee_link)


class CalibratedArmConfig(ComponentConfig):
    """The arm's calibration a calibrated baseline assumes."""

    kinematic_model: Literal["puma560", "urdf"] = Field(
        "puma560",
        description="calibration assumed: the robot's kinematic model; 'puma560', the standard DH table of Corke's "
        "Robotics Toolbox (uvservo.math.puma560.PUMA560_DH), whose last frame is the flange; 'urdf', the joints "
        "of the URDF file 'urdf' from base_link to ee_link (uvservo.math.urdf.UrdfChain), chosen by giving urdf",
    )
    urdf: str | None = Field(
        None,
        description="calibration assumed: the arm's URDF, a file path or a name inside PyBullet's data folder "
        "('franka_panda/panda.urdf'), for kinematic_model = 'urdf'; its joint origins, axes and limits are the "
        "kinematic model",
    )
    base_link: str | None = Field(
        None,
        description="calibration assumed: the URDF link the chain starts from; 'none': the URDF's root link",
    )
    ee_link: str | None = Field(
        None,
        description="calibration assumed: the URDF link the camera is mounted on (the flange); 'none': the one "
        "leaf link below base_link",
    )
    camera_translation_m: Vec3 = Field(
        (0.0, 0.0, 0.06),
        description="calibration assumed (hand-eye): the camera centre in the flange frame (the last DH frame, or "
        "ee_link's), metres; default: the puma560 robot's mount",
    )
    camera_rotation_deg: Vec3 = Field(
        (0.0, 0.0, 45.0),
        description="calibration assumed (hand-eye): the camera orientation in the flange frame, scipy 'xyz' Euler "
        "angles, degrees; default: the puma560 robot's mount",
    )

    @model_validator(mode="before")
    @classmethod
    def _urdf_selects_its_model(cls, data):
        urdf = data.get("urdf") if isinstance(data, dict) else None
        if urdf is not None and str(urdf).strip().lower() != "none" and "kinematic_model" not in data:
            data = {**data, "kinematic_model": "urdf"}
        return data

    @model_validator(mode="after")
    def _model_fields_agree(self):
        given = [f for f in _URDF_FIELDS if getattr(self, f) is not None]
        if self.kinematic_model != "urdf" and given:
            raise ValueError(
                f"{', '.join(given)} describe a URDF chain, but kinematic_model is {self.kinematic_model!r}; "
                "set kinematic_model = 'urdf' (or leave it out) to use the URDF"
            )
        if self.kinematic_model == "urdf":
            if self.urdf is None:
                raise ValueError("kinematic_model = 'urdf' needs urdf, a file path or a name inside PyBullet's data folder")
            try:
                _urdf_chain(self.urdf, self.base_link, self.ee_link)
            except (OSError, ValueError) as err:
                raise ValueError(f"urdf {self.urdf!r}: {err}") from None
        return self


def kinematic_model(config: CalibratedArmConfig) -> KinematicModel:
    """The kinematic model ``config`` selects."""
    if config.kinematic_model == "urdf":
        return _urdf_chain(config.urdf, config.base_link, config.ee_link)
    return puma560_model()


class CalibratedJacobianEstimator(RunSizedJacobianEstimator):
    """An analytic estimator over the configured arm calibration; subclasses give the interaction matrix.

    ``analytic = True``: the loop runs no exploratory motions for it and takes
    ``J_desired`` from it (see :class:`uvservo.interfaces.JacobianEstimator`).
    """

    analytic = True

    def _setup(self) -> None:
        c = self.config
        self.model: KinematicModel = kinematic_model(c)
        self._T_flange_cam = make_transform(euler_xyz_deg(c.camera_rotation_deg), c.camera_translation_m)
        self._cVe = twist_transform(invert_transform(self._T_flange_cam))

    @property
    def n_joints(self) -> int:
        """The joints of the kinematic model: a run must have as many."""
        return self.model.n_joints

    def _clear(self) -> None:
        """Forget the run's samples (subclasses extend it)."""
        self._q: np.ndarray | None = None
        self._s: np.ndarray | None = None

    def _check_run(self, n_joints: int, n_features: int) -> None:
        """Raises ValueError when ``n_joints`` is not the kinematic model's."""
        joints = self.model.n_joints
        if n_joints != joints:
            which = repr(self.config.kinematic_model)
            if self.config.kinematic_model == "urdf":
                which += f" ({self.config.urdf}, {self.model.name})"
            raise ValueError(
                f"{type(self).__name__}.reset: the kinematic model {which} has {joints} joints, but the robot has "
                f"{n_joints}; set kinematic_model to the robot's"
            )

    def _last_features(self) -> np.ndarray:
        if self._s is None:
            raise SingularJacobianError(
                f"{type(self).__name__} has no features yet: its Jacobian depends on them; call update(q, s) first"
            )
        return self._s

    def camera_pose(self, q: np.ndarray) -> np.ndarray:
        """``T_base_cam (4, 4)`` at joints ``q (n,)`` rad, by the configured kinematic model and hand-eye transform."""
        return self.model.T_base_flange(q) @ self._T_flange_cam

    def camera_jacobian(self, q: np.ndarray) -> np.ndarray:
        """``cVe eJe (6, n)`` at ``q (n,)`` rad: joint rates to the camera twist in the camera frame."""
        return self._cVe @ self.model.flange_jacobian(q)

    def needs_exploration(self, q: np.ndarray) -> bool:
        """Never: the Jacobian comes from the calibration."""
        self._check_q(q, "needs_exploration")
        return False

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Ignored: an analytic estimator has no measured seed (the loop never asks for one)."""
