"""Recursive least-squares Jacobian estimator with exponential forgetting.

Hosoda & Asada (1994); Piepmeier, McMurray & Lipkin (2004).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.config import HealthConfig
from uvservo.estimation.rls import rls_update

from ._base import RecursiveJacobianEstimator

__all__ = ["RlsJacobianEstimatorConfig", "RlsJacobianEstimator"]


class RlsJacobianEstimatorConfig(HealthConfig):
    """Parameters of :class:`RlsJacobianEstimator`."""

    forgetting: float = Field(
        0.95, gt=0, le=1, description="forgetting factor lambda in (0, 1]: a sample k steps old weighs lambda^k"
    )
    initial_covariance_per_rad2: float = Field(
        1e4,
        gt=0,
        description="P0 = c I (1/rad^2) at initialize: 1/c is the weight of the exploratory Jacobian, "
        "in rad^2 of joint motion",
    )
    max_covariance_per_rad2: float | None = Field(
        1e8, gt=0, description="bound on the eigenvalues of P against wind-up without excitation; None: no bound"
    )
    min_joint_step_rad: float = Field(
        1e-9, ge=0, description="joint steps ||dq|| at or below this carry no information and are skipped"
    )


class RlsJacobianEstimator(RecursiveJacobianEstimator):
    """Starts from the exploratory Jacobian, then one RLS step per sample.

    Each new sample is differenced against the previous one and fed to
    :func:`~uvservo.estimation.rls.rls_update`.
    """

    Config = RlsJacobianEstimatorConfig

    def _clear(self) -> None:
        self._P: np.ndarray | None = None
        super()._clear()

    @property
    def covariance(self) -> np.ndarray | None:
        """``(n, n)`` RLS covariance P (1/rad^2), None before initialize."""
        return None if self._P is None else self._P.copy()

    def _seed(self, J: np.ndarray) -> None:
        self._P = self.config.initial_covariance_per_rad2 * np.eye(self._n)

    def _step(self, dq: np.ndarray, ds: np.ndarray) -> None:
        J_new, P_new = rls_update(
            self._J,
            self._P,
            dq,
            ds,
            self.config.forgetting,
            min_step=self.config.min_joint_step_rad,
            max_covariance=self.config.max_covariance_per_rad2,
        )
        accepted = self._health.accept(J_new)
        if accepted is J_new:
            self._J, self._P = J_new, P_new
        elif accepted is not None:
            # rolled back: the covariance that produced the bad estimate goes too
            self._J = accepted
            self._seed(accepted)
