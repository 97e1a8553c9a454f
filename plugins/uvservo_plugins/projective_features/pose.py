"""The PBVS feature: the current camera's pose in the desired camera's frame, from ``cv2.solvePnP``."""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import Field, field_validator

from uvservo.errors import ConfigError, DegenerateGeometryError, LostFeaturesError
from uvservo.interfaces import ProjectiveFeature
from uvservo.math.interaction import pose_feature
from uvservo.math.projection import intrinsic_matrix
from uvservo.math.transforms import invert_transform, make_transform

from .._intrinsics import IntrinsicsConfig
from ._distinct import check_distinct_points

__all__ = ["PoseFeature", "PoseFeatureConfig"]

#: The default scene's 6-point target (uvservo.math.scenario.DEFAULT_TARGET_POINTS_M), metres; written out here
#: because it is the calibration the feature assumes, not something it reads from the simulation.
_DEFAULT_MODEL_POINTS_M: tuple[tuple[float, float, float], ...] = (
    (-0.15, -0.10, 1.00),
    (0.12, -0.14, 0.95),
    (0.16, 0.10, 1.10),
    (-0.10, 0.15, 1.05),
    (0.02, -0.02, 0.85),
    (0.05, 0.08, 1.20),
)

#: fewest visible points solvePnP is given
_MIN_POINTS = 4


class PoseFeatureConfig(IntrinsicsConfig):
    """The calibration the pose feature assumes: intrinsics and the target's 3-D model."""

    model_points_m: tuple[tuple[float, float, float], ...] = Field(
        _DEFAULT_MODEL_POINTS_M,
        min_length=_MIN_POINTS,
        description="calibration assumed: the target's 3-D model, (N, 3) metres in any frame fixed to the target, "
        "one row per target point in the order of the point ids; default: the default scene's 6-point target",
    )

    @field_validator("model_points_m")
    @classmethod
    def _not_collinear(cls, value):
        X = np.asarray(value, dtype=float)
        centred = X - X.mean(axis=0)
        sv = np.linalg.svd(centred, compute_uv=False)
        if not sv[1] > 1e-9 * max(sv[0], 1e-300):
            raise ValueError(f"the model points are collinear or coincide, so they do not fix a pose; got {value}")
        return value


class PoseFeature(ProjectiveFeature):
    """``s = (t, theta u) (6,)``: the current camera's pose in the desired camera's frame; ``s_desired = 0``.

    Both poses of the target come from ``cv2.solvePnP`` (EPnP, refined by
    Levenberg-Marquardt) on the configured model and intrinsics: ``T_d_c =
    T_desired_target inv(T_current_target)``, ``t`` its translation (m),
    ``theta u`` its rotation (rad). Points missing from the current view are
    left out while at least 4 remain. Pair it with the ``pbvs`` estimator.
    """

    Config = PoseFeatureConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        self.K = intrinsic_matrix(c.focal_length_px, *c.principal_point_px)
        self.model_points_m = np.array(c.model_points_m, dtype=float)
        self._desired: tuple[bytes, np.ndarray] | None = None

    def _points(self, points, view: str) -> np.ndarray:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"{type(self).__name__}: the {view} view must have shape (N, 2), pixels; got {pts.shape}")
        if len(pts) != len(self.model_points_m):
            raise ConfigError(
                f"{type(self).__name__}: model_points_m has {len(self.model_points_m)} points, but the {view} view "
                f"has {len(pts)}; give one model point per target point, in the order of the point ids"
            )
        return pts

    def target_pose(self, points: np.ndarray, view: str = "current") -> np.ndarray:
        """``T_cam_target (4, 4)``: the model's pose in the camera that sees it at ``points (N, 2)`` pixels.

        Raises
        ------
        LostFeaturesError
            Fewer than 4 points are visible.
        DegenerateGeometryError
            solvePnP finds no pose with every visible point in front of the camera.
        """
        pts = self._points(points, view)
        seen = np.all(np.isfinite(pts), axis=1)
        if seen.sum() < _MIN_POINTS:
            lost = np.flatnonzero(~seen).tolist()
            raise LostFeaturesError(
                f"{type(self).__name__}: points {lost} are missing from the {view} view; solvePnP needs at least "
                f"{_MIN_POINTS} of the {len(pts)}"
            )
        X, x = self.model_points_m[seen], pts[seen]
        ok, rvec, tvec = cv2.solvePnP(X, x, self.K, None, flags=cv2.SOLVEPNP_EPNP)
        if ok:
            rvec, tvec = cv2.solvePnPRefineLM(X, x, self.K, None, rvec, tvec)
        if not ok or not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
            raise DegenerateGeometryError(f"{type(self).__name__}: solvePnP found no pose of the model in the {view} view")
        T = make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel())
        depth = X @ T[2, :3] + T[2, 3]
        if not np.all(depth > 0):
            raise DegenerateGeometryError(
                f"{type(self).__name__}: the pose solvePnP found for the {view} view puts model points "
                f"{np.flatnonzero(depth <= 0).tolist()} behind the camera: the model, the intrinsics or the "
                "point order does not fit the image"
            )
        return T

    def _desired_pose(self, desired: np.ndarray) -> np.ndarray:
        desired = np.asarray(desired, dtype=float)
        key = desired.tobytes()
        if self._desired is None or self._desired[0] != key:
            self._desired = (key, self.target_pose(desired, "desired"))
        return self._desired[1]

    def start(self, initial: np.ndarray, desired: np.ndarray, auxiliary=()) -> np.ndarray:
        """Begin a run: the desired pose of the target; returns ``s_desired = 0 (6,)``."""
        check_distinct_points(
            type(self).__name__, {"initial": np.asarray(initial, float), "desired": np.asarray(desired, float)}, _MIN_POINTS
        )
        self._desired = None
        self._points(initial, "initial")
        self._desired_pose(desired)
        return np.zeros(6)

    def compute(self, initial: np.ndarray, current: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """``s = (t m, theta u rad) (6,)`` of the current camera in the desired camera's frame."""
        T_d_target = self._desired_pose(desired)
        T_c_target = self.target_pose(current, "current")
        return pose_feature(T_d_target @ invert_transform(T_c_target))
