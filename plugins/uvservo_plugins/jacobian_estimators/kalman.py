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

from uvservo.errors import SingularJacobianError
from uvservo.estimation.checks import as_vector, check_seed_jacobian, check_sizes
from uvservo.estimation.health import HealthConfig, JacobianHealth
from uvservo.estimation.kalman import kalman_measurement_matrix
from uvservo.interfaces import JacobianEstimator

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


class KalmanJacobianEstimator(JacobianEstimator):
    """Starts from the exploratory Jacobian, then one predict + update per sample."""

    Config = KalmanJacobianEstimatorConfig

    def __init__(self, config: KalmanJacobianEstimatorConfig | None = None, **params):
        super().__init__(config, **params)
        self._health = JacobianHealth.from_config(self.config)
        self._n: int | None = None
        self._m: int | None = None
        self._clear()

    def _clear(self) -> None:
        self._kf: KalmanFilter | None = None
        self._J: np.ndarray | None = None
        self._q_prev: np.ndarray | None = None
        self._s_prev: np.ndarray | None = None
        self._health.reset()

    @property
    def health(self) -> JacobianHealth:
        """The estimate's health tracker (read it, do not drive it)."""
        return self._health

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

    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run with ``n_joints`` joints and ``n_features`` features; forget everything."""
        self._n, self._m = check_sizes(f"{type(self).__name__}.reset", n_joints, n_features)
        self._clear()

    def _sizes(self, where: str) -> tuple[int, int]:
        if self._n is None:
            raise RuntimeError(f"{type(self).__name__}.{where}: call reset(n_joints, n_features) first")
        return self._n, self._m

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

    def update(self, q: np.ndarray, s: np.ndarray) -> None:
        """Feed a sample: joints ``q (n,)`` rad, features ``s (M,)``."""
        n, m = self._sizes("update")
        where = f"{type(self).__name__}.update"
        q = as_vector(q, n, "q", where)
        s = as_vector(s, m, "s", where)
        if self._kf is None or self._q_prev is None:
            self._q_prev, self._s_prev = q, s
            return
        dq = q - self._q_prev
        if float(np.linalg.norm(dq)) <= self.config.min_joint_step_rad:
            return
        ds = s - self._s_prev
        self._health.observe(self._J, dq, ds)
        kf = self._kf
        P_before = kf.P.copy()
        kf.predict()
        if self.config.covariance == "shared":
            kf.update(ds[None, :], H=dq[None, :])
        else:
            kf.update(ds[:, None], H=kalman_measurement_matrix(dq, m))
        J_new = self._state_jacobian(kf)
        accepted = self._health.accept(J_new)
        if accepted is J_new:
            self._J = J_new
        elif accepted is not None:
            # rolled back: the filter restarts from the last good mean and the prior covariance
            kf.P = P_before
            self._J = accepted
            kf.x = accepted.T.copy() if self.config.covariance == "shared" else accepted.reshape(-1, 1).copy()
        self._q_prev, self._s_prev = q, s

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The current estimate ``J (M, n)`` (a copy); ``q (n,)`` rad is checked only."""
        n, _ = self._sizes("jacobian")
        as_vector(q, n, "q", f"{type(self).__name__}.jacobian")
        if self._J is None:
            raise SingularJacobianError(
                f"{type(self).__name__} has no estimate yet: call initialize(q, s, J) with the "
                "exploratory Jacobian (eq. 7-8) first"
            )
        return self._J.copy()

    def needs_exploration(self, q: np.ndarray) -> bool:
        """True before :meth:`initialize` and while the health tracker requests it."""
        n, _ = self._sizes("needs_exploration")
        as_vector(q, n, "q", f"{type(self).__name__}.needs_exploration")
        return self._J is None or self._health.needs_exploration

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Seed with the exploratory Jacobian ``J (M, n)`` measured at ``q (n,)``, ``s (M,)``; reset P."""
        n, m = self._sizes("initialize")
        where = f"{type(self).__name__}.initialize"
        q = as_vector(q, n, "q", where)
        s = as_vector(s, m, "s", where)
        J = check_seed_jacobian(J, (m, n), where)
        self._health.start(J)
        self._J = J.copy()
        self._kf = self._new_filter(self._J)
        self._q_prev, self._s_prev = q, s
