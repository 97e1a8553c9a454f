"""Kalman-filter Jacobian estimator on ``vec(J)`` (filterpy ``KalmanFilter``).

Random-walk model: ``x = vec(J)`` row-major (``M n``), ``F = I``,
``Q = process_variance I``; measurement ``z = ds``,
``H = I_M kron dq^T`` (rebuilt every step), ``R = measurement_variance I``;
``P0 = initial_variance I`` at :meth:`KalmanJacobianEstimator.initialize`.

``covariance = "shared"`` (default) exploits that, with these isotropic
``P0``, ``Q`` and ``R``, the ``(M n, M n)`` covariance stays
``I_M kron P`` with one ``(n, n)`` block shared by every row of J. The
filterpy filter then runs with ``dim_x = n``, ``dim_z = 1`` and the state
held as the ``(n, M)`` matrix ``J^T`` (one column per row of J, all sharing
``P``): ``H = dq^T``, ``z = ds^T``. Same posterior as the full filter, at
``O(n^2 M)`` per step. ``covariance = "full"`` runs the literal
``dim_x = M n`` filter, ``O((M n)^3)`` per step, kept as a reference.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from filterpy.kalman import KalmanFilter
from pydantic import Field

from uvservo.estimation.health import HealthConfig
from uvservo.estimation.kalman import kalman_measurement_matrix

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
        self._kf: KalmanFilter | None = None
        super()._clear()

    @property
    def filter(self) -> KalmanFilter | None:
        """The underlying filterpy filter (None before initialize)."""
        return self._kf

    def covariance_matrix(self) -> np.ndarray | None:
        """Full ``(M n, M n)`` covariance of row-major ``vec(J)``; None before initialize."""
        if self._kf is None:
            return None
        if self.config.covariance == "shared":
            return np.kron(np.eye(self._m), self._kf.P)
        return self._kf.P.copy()

    def _new_filter(self, J: np.ndarray) -> KalmanFilter:
        n, m = self._n, self._m
        c = self.config
        if c.covariance == "shared":
            kf = KalmanFilter(dim_x=n, dim_z=1)
            kf.x = J.T.copy()
            kf.R = np.array([[c.measurement_variance]])
        else:
            kf = KalmanFilter(dim_x=m * n, dim_z=m)
            kf.x = J.reshape(-1, 1).copy()
            kf.R = c.measurement_variance * np.eye(m)
        kf.F = np.eye(kf.dim_x)
        kf.P = c.initial_variance * np.eye(kf.dim_x)
        kf.Q = c.process_variance * np.eye(kf.dim_x)
        return kf

    def _state_jacobian(self, kf: KalmanFilter) -> np.ndarray:
        if self.config.covariance == "shared":
            return kf.x.T.copy()
        return kf.x.reshape(self._m, self._n).copy()

    def _seed(self, J: np.ndarray) -> None:
        self._kf = self._new_filter(J)

    def _step(self, dq: np.ndarray, ds: np.ndarray) -> None:
        kf = self._kf
        P_before = kf.P.copy()
        kf.predict()
        if self.config.covariance == "shared":
            kf.update(ds[None, :], H=dq[None, :])
        else:
            kf.update(ds[:, None], H=kalman_measurement_matrix(dq, self._m))
        J_new = self._state_jacobian(kf)
        accepted = self._health.accept(J_new)
        if accepted is J_new:
            self._J = J_new
        elif accepted is not None:
            # rolled back: the filter restarts from the last good mean and the prior covariance
            kf.P = P_before
            self._J = accepted
            kf.x = accepted.T.copy() if self.config.covariance == "shared" else accepted.reshape(-1, 1).copy()
