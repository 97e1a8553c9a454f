"""Rank-one Broyden Jacobian estimator (Jägersand; Hosoda & Asada)."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.config import HealthConfig
from uvservo.estimation.broyden import broyden_update

from ._base import RecursiveJacobianEstimator

__all__ = ["BroydenJacobianEstimatorConfig", "BroydenJacobianEstimator"]


class BroydenJacobianEstimatorConfig(HealthConfig):
    """Parameters of :class:`BroydenJacobianEstimator`."""

    alpha: float = Field(
        1.0, gt=0, lt=2, description="Broyden step in (0, 2); 1 makes each update satisfy J dq = ds exactly"
    )
    min_joint_step_rad: float = Field(
        1e-9, ge=0, description="joint steps ||dq|| at or below this carry no information and are skipped"
    )


class BroydenJacobianEstimator(RecursiveJacobianEstimator):
    """Starts from the exploratory Jacobian, then one rank-one update per sample.

    Each new sample is differenced against the previous one,
    ``dq = q - q_prev``, ``ds = s - s_prev``, and
    ``J <- J + alpha (ds - J dq) dq^T / (dq^T dq)``.
    """

    Config = BroydenJacobianEstimatorConfig

    def _step(self, dq: np.ndarray, ds: np.ndarray) -> None:
        J_new = broyden_update(self._J, dq, ds, self.config.alpha, min_step=self.config.min_joint_step_rad)
        accepted = self._health.accept(J_new)
        if accepted is not None:
            self._J = accepted
