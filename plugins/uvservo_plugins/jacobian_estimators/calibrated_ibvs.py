"""Classical calibrated IBVS: the analytic Jacobian of image points, ``J = L(s, Z) cVe eJe(q)``."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from uvservo.errors import ConfigError
from uvservo.math.interaction import (
    inverse_depth_measurement,
    normalized_points,
    pixel_point_interaction_matrix,
    propagate_depths,
)
from uvservo.math.projection import intrinsic_matrix
from uvservo.math.transforms import invert_transform

from .._intrinsics import IntrinsicsConfig
from ._calibrated import CalibratedArmConfig, CalibratedJacobianEstimator

__all__ = ["CalibratedIbvsJacobianEstimatorConfig", "CalibratedIbvsJacobianEstimator"]

#: inverse depths are kept at least this, 1/m (a point 1 km away): an estimate never reaches zero or below
_MIN_INVERSE_DEPTH_PER_M = 1e-3

#: the opening of the descriptions of the depth filter's fields
_ESTIMATED = "depth = 'estimated': "


class CalibratedIbvsJacobianEstimatorConfig(CalibratedArmConfig, IntrinsicsConfig):
    """The calibration classical IBVS assumes: intrinsics, hand-eye, kinematic model and depths."""

    depth: Literal["desired", "estimated"] = Field(
        "desired",
        description="depth Z of each point in the interaction matrix: 'desired', the desired depths Z* (constant); "
        "'estimated', 1/Z estimated online per point from the image motion between samples and the camera motion "
        "the kinematic model gives, starting from 1/Z*",
    )
    depth_m: float = Field(
        1.0,
        gt=0,
        description="calibration assumed: the desired depth Z* of every point when desired_depths_m is not given, "
        "metres; default: 1 m, the default target's distance (one depth for a non-planar target can make IBVS "
        "unstable: give desired_depths_m, or depth = 'estimated')",
    )
    desired_depths_m: tuple[float, ...] | None = Field(
        None,
        min_length=1,
        description="calibration assumed: the desired depth Z* of each point in the desired camera, metres, in the "
        "order of the point ids; 'none': depth_m for every point",
    )
    # the online inverse-depth filter of depth = 'estimated'
    depth_noise_px: float = Field(
        0.1, gt=0, description=_ESTIMATED + "image noise the inverse-depth filter assumes, pixels"
    )
    inverse_depth_prior_std_per_m: float = Field(
        0.5, gt=0, description=_ESTIMATED + "standard deviation of the prior 1/Z* of each point, 1/m"
    )
    inverse_depth_process_std_per_m: float = Field(
        0.01, ge=0, description=_ESTIMATED + "standard deviation of the change of 1/Z per sample beyond the "
        "modelled motion, 1/m"
    )
    min_depth_m: float = Field(0.01, gt=0, description=_ESTIMATED + "estimates are kept at least this, metres")

    @field_validator("desired_depths_m")
    @classmethod
    def _positive(cls, value):
        if value is not None and not all(z > 0 for z in value):
            raise ValueError(f"every desired depth must be > 0 metres, got {value}")
        return value


class CalibratedIbvsJacobianEstimator(CalibratedJacobianEstimator):
    """Classical calibrated IBVS: ``J = L(s, Z) cVe eJe(q)`` for image points ``s = [u1, v1, ...]`` pixels.

    ``L`` is the point interaction matrix in pixels (intrinsics applied) at
    the current points with the desired depths, or with per-point depths
    estimated online (``depth = "estimated"``: a scalar Kalman filter on 1/Z
    per point, propagated through the camera motion of the kinematic model
    and corrected by triangulating the last image motion); ``cVe eJe(q)``
    comes from the kinematic model and the hand-eye transform. Pair it with
    the ``image-points`` feature. It computes and never explores.
    """

    Config = CalibratedIbvsJacobianEstimatorConfig

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        c = self.config
        self.K = intrinsic_matrix(c.focal_length_px, *c.principal_point_px)

    def _clear(self) -> None:
        super()._clear()
        self._T: np.ndarray | None = None
        self._rho: np.ndarray | None = None
        self._var: np.ndarray | None = None

    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run; ``n_features`` must be ``2 N`` for N image points (N desired depths when they are given).

        Raises
        ------
        ValueError
            ``n_joints`` is not the kinematic model's, or ``n_features`` is odd.
        ConfigError
            ``desired_depths_m`` has not one depth per image point.
        """
        super().reset(n_joints, n_features)
        if n_features % 2:
            raise ValueError(
                f"{type(self).__name__}.reset: n_features must be 2 N for N image points (u, v), pixels; got "
                f"{n_features}. Pair it with the 'image-points' feature"
            )
        depths = self.config.desired_depths_m
        if depths is not None and len(depths) != n_features // 2:
            raise ConfigError(
                f"{type(self).__name__}: desired_depths_m gives {len(depths)} depths, but the image has "
                f"{n_features // 2} points; give one desired depth per target point, in the order of the point ids"
            )

    @property
    def desired_depths_m(self) -> np.ndarray:
        """``(N,)`` the desired depths Z* assumed, metres."""
        _, m = self._sizes("desired_depths_m")
        depths = self.config.desired_depths_m
        return np.full(m // 2, self.config.depth_m) if depths is None else np.array(depths, dtype=float)

    @property
    def depths_m(self) -> np.ndarray:
        """``(N,)`` the depths the interaction matrix uses now, metres (Z*, or the current estimates)."""
        if self.config.depth == "estimated" and self._rho is not None:
            return 1.0 / self._rho
        return self.desired_depths_m

    def update(self, q: np.ndarray, s: np.ndarray) -> None:
        """One sample: joints ``q (n,)`` rad, image points ``s (2N,)`` pixels."""
        q, s = self._check_sample(q, s, "update")
        T = self.camera_pose(q)
        if self.config.depth == "estimated":
            self._estimate_depths(T, s)
        self._q, self._s, self._T = q, s, T

    def _estimate_depths(self, T: np.ndarray, s: np.ndarray) -> None:
        """Fold the motion from the previous sample to ``T (4, 4)``, ``s (2N,)`` into the 1/Z filter."""
        c = self.config
        max_rho = 1.0 / c.min_depth_m
        if self._rho is None:
            self._rho = np.clip(1.0 / self.desired_depths_m, _MIN_INVERSE_DEPTH_PER_M, max_rho)
            self._var = np.full(self._rho.shape, c.inverse_depth_prior_std_per_m**2)
            return
        T_a_b = invert_transform(self._T) @ T
        xy_a = normalized_points(self._s.reshape(-1, 2), self.K)
        xy_b = normalized_points(s.reshape(-1, 2), self.K)
        # predict: move each point's estimate with the camera
        Z_a = 1.0 / self._rho
        Z_b = np.maximum(propagate_depths(xy_a, Z_a, T_a_b), c.min_depth_m)
        slope = (np.column_stack([xy_a, np.ones(len(xy_a))]) @ T_a_b[:3, 2]) * (Z_a / Z_b) ** 2  # d(1/Z_b)/d(1/Z_a)
        rho = 1.0 / Z_b
        var = slope**2 * self._var + c.inverse_depth_process_std_per_m**2
        # correct: the inverse depth triangulated from the image motion, weighed by the baseline
        measured, weight = inverse_depth_measurement(xy_a, xy_b, T_a_b)
        seen = weight > 0
        sigma = c.depth_noise_px / c.focal_length_px  # of a normalized coordinate
        k = np.zeros_like(rho)
        k[seen] = var[seen] / (var[seen] + 2.0 * sigma**2 / weight[seen])
        rho = rho + k * np.where(seen, measured - rho, 0.0)
        self._rho = np.clip(rho, _MIN_INVERSE_DEPTH_PER_M, max_rho)
        self._var = (1.0 - k) * var

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """``J = L(s, Z) cVe eJe(q) (2N, n)``, pixels per radian, at ``q (n,)`` rad and the last points ``s``."""
        q = self._check_q(q, "jacobian")
        uv = self._last_features().reshape(-1, 2)
        return pixel_point_interaction_matrix(uv, self.depths_m, self.K) @ self.camera_jacobian(q)
