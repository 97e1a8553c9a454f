"""Position-based visual servoing: the analytic Jacobian of the pose feature, ``J = L_pose(s) cVe eJe(q)``."""

from __future__ import annotations

import numpy as np

from uvservo.errors import ConfigError
from uvservo.math.interaction import pose_interaction_matrix

from ._calibrated import CalibratedArmConfig, CalibratedJacobianEstimator

__all__ = ["PbvsJacobianEstimatorConfig", "PbvsJacobianEstimator"]


class PbvsJacobianEstimatorConfig(CalibratedArmConfig):
    """The calibration PBVS's Jacobian assumes: hand-eye and kinematic model (the intrinsics and the target
    model are the ``pose`` feature's)."""


class PbvsJacobianEstimator(CalibratedJacobianEstimator):
    """PBVS: ``J = L_pose(s) cVe eJe(q) (6, n)`` for ``s = (t, theta u)`` of the ``pose`` feature.

    ``L_pose = [[R_desired_current, 0], [0, L_thetau]]``; ``cVe eJe(q)`` comes
    from the kinematic model and the hand-eye transform. With the
    proportional law (``beta = 0``) the camera centre goes to the goal on a
    straight line in the desired frame while the rotation is undone about a
    fixed axis. It computes and never explores.
    """

    Config = PbvsJacobianEstimatorConfig

    #: features of the pose feature: translation (m) then theta u (rad)
    n_pose_features = 6

    def update(self, q: np.ndarray, s: np.ndarray) -> None:
        """One sample: joints ``q (n,)`` rad, pose features ``s (6,)`` (m, rad).

        Raises ConfigError when the run's features are not the 6 of the pose feature.
        """
        q, s = self._check_sample(q, s, "update")
        if s.shape != (self.n_pose_features,):
            raise ConfigError(
                f"{type(self).__name__} needs the 6 pose features (t m, theta u rad) of the 'pose' feature; the run "
                f"has {s.size} features. Set feature.name = \"pose\""
            )
        self._q, self._s = q, s

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J (6, n)`` at ``q (n,)`` rad and the last pose features ``s``: m and rad per radian."""
        q = self._check_q(q, "jacobian")
        return pose_interaction_matrix(self._last_features()) @ self.camera_jacobian(q)
