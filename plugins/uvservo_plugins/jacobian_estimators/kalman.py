"""Kalman-filter Jacobian estimator on ``vec(J)``.

Random-walk model: ``x = vec(J)`` row-major (``M n``), ``F = I``,
``Q = process_variance I``; measurement ``z = ds``,
``H = I_M kron dq^T`` (rebuilt every step), ``R = measurement_variance I``;
``P0 = initial_variance I`` at :meth:`KalmanJacobianEstimator.initialize`.

``covariance = "shared"`` (default) exploits that, with these isotropic
``P0``, ``Q`` and ``R``, the ``(M n, M n)`` covariance stays
``I_M kron P`` with one ``(n, n)`` block shared by every row of J: each
step is :func:`~uvservo.estimation.kalman.kalman_jacobian_update`, the same
posterior as the full filter at ``O(M n + n^2)`` per step.
``covariance = "full"`` runs the literal ``dim_x = M n`` filterpy
``KalmanFilter``, ``O((M n)^3)`` per step, kept as a reference.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from filterpy.kalman import KalmanFilter
from pydantic import Field

from uvservo.config import HealthConfig
from uvservo.estimation.kalman import kalman_jacobian_update, kalman_measurement_matrix

from ._base import RecursiveJacobianEstimator

__all__ = ["KalmanJacobianEstimatorConfig", "KalmanJacobianEstimator"]


class KalmanJacobianEstimatorConfig(HealthConfig):
    """Parameters of :class:`KalmanJacobianEstimator`."""

    process_variance: float = Field(
        1e-6, ge=0, description="random-walk variance of each Jacobian entry per sample, (feature/rad)^2"
    )
    measurement_variance: float = Field(
        1e-8, gt=0, description="variance of each feature difference ds, (feature unit)^2"
    )
    initial_variance: float = Field(
        1e-3,
        gt=0,
        description="P0 = c I at initialize: variance of each entry of the exploratory Jacobian, (feature/rad)^2",
    )
    covariance: Literal["shared", "full"] = Field(
        "shared",
        description="'shared': (n, n) covariance block shared by the rows of J (exact, fast); "
        "'full': the literal (M n, M n) filter",
    )
    min_joint_step_rad: float = Field(
        1e-9, ge=0, description="joint steps ||dq|| at or below this carry no information and are skipped"
    )


class KalmanJacobianEstimator(RecursiveJacobianEstimator):
    """Starts from the exploratory Jacobian, then one predict + update per sample."""

    Config = KalmanJacobianEstimatorConfig

    def _clear(self) -> None:
        self._P: np.ndarray | None = None  # the shared (n, n) block
        self._kf: KalmanFilter | None = None  # the full filter
        super()._clear()

    @property
    def filter(self) -> KalmanFilter | None:
        """The filterpy filter of ``covariance = "full"`` (None before initialize, and with "shared")."""
        return self._kf

    def covariance_matrix(self) -> np.ndarray | None:
        """Full ``(M n, M n)`` covariance of row-major ``vec(J)``; None before initialize."""
        if self.config.covariance == "shared":
            return None if self._P is None else np.kron(np.eye(self._m), self._P)
        return None if self._kf is None else self._kf.P.copy()

    def _new_filter(self, J: np.ndarray) -> KalmanFilter:
        m, c = self._m, self.config
        kf = KalmanFilter(dim_x=m * self._n, dim_z=m)
        kf.x = J.reshape(-1, 1).copy()
        kf.R = c.measurement_variance * np.eye(m)
        kf.F = np.eye(kf.dim_x)
        kf.P = c.initial_variance * np.eye(kf.dim_x)
        kf.Q = c.process_variance * np.eye(kf.dim_x)
        return kf

    def _seed(self, J: np.ndarray) -> None:
        if self.config.covariance == "shared":
            self._P = self.config.initial_variance * np.eye(self._n)
        else:
            self._kf = self._new_filter(J)

    def _step(self, dq: np.ndarray, ds: np.ndarray) -> None:
        if self.config.covariance == "shared":
            self._shared_step(dq, ds)
        else:
            self._full_step(dq, ds)

    def _shared_step(self, dq: np.ndarray, ds: np.ndarray) -> None:
        c = self.config
        J_new, P_new = kalman_jacobian_update(
            self._J, self._P, dq, ds, c.process_variance, c.measurement_variance, min_step=c.min_joint_step_rad
        )
        accepted = self._health.accept(J_new)
        if accepted is J_new:
            self._J, self._P = J_new, P_new
        elif accepted is not None:
            # rolled back: the filter restarts from the last good mean and the prior covariance
            self._J = accepted

    def _full_step(self, dq: np.ndarray, ds: np.ndarray) -> None:
        kf = self._kf
        P_before = kf.P.copy()
        kf.predict()
        kf.update(ds[:, None], H=kalman_measurement_matrix(dq, self._m))
        J_new = kf.x.reshape(self._m, self._n).copy()
        accepted = self._health.accept(J_new)
        if accepted is J_new:
            self._J = J_new
        elif accepted is not None:
            # rolled back, as in the shared filter
            kf.P = P_before
            self._J = accepted
            kf.x = accepted.reshape(-1, 1).copy()
