"""Robust local Jacobian estimator: paper eq. 6 with an M-estimator (IRLS)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from uvservo.estimation.robust import solve_jacobian_irls_unchecked
from uvservo_plugins.jacobian_estimators.least_squares import (
    LeastSquaresJacobianEstimator,
    LeastSquaresJacobianEstimatorConfig,
)

__all__ = ["RobustJacobianEstimatorConfig", "RobustJacobianEstimator"]


class RobustJacobianEstimatorConfig(LeastSquaresJacobianEstimatorConfig):
    """Parameters of :class:`RobustJacobianEstimator` (plus those of the L2 estimator)."""

    loss: Literal["huber", "tukey"] = Field(
        "tukey", description="M-estimator: 'tukey' bisquare rejects outliers, 'huber' bounds their influence"
    )
    tuning_constant: float | None = Field(
        None, gt=0, description="in units of the MAD residual scale; default 1.345 (huber), 4.685 (tukey)"
    )
    irls_iterations: int = Field(20, ge=1, description="maximum IRLS iterations per stage")
    max_scale_growth: float | None = Field(
        10.0,
        gt=1,
        description="the residual scale of a fit may be at most this times the previous fit's; keeps "
        "rejecting outliers in neighbourhoods that happen to be half outliers (MAD breakdown); None: no cap",
    )
    anchor: Literal["query", "affine"] = Field(
        "affine",
        description="'affine' (default here) fits an intercept so an outlying newest sample is rejected "
        "like any other; 'query' differences to it as in eq. 6",
    )


class RobustJacobianEstimator(LeastSquaresJacobianEstimator):
    """As :class:`LeastSquaresJacobianEstimator`, with a Huber or Tukey cost on each sample's residual norm.

    The IRLS starts from the prior (previous or exploratory estimate), and
    the same prior regularisation applies. ``last_diagnostics`` holds the
    :class:`~uvservo.estimation.robust.RobustDiagnostics` of the last fit
    (its ``weights`` mark the outliers).
    """

    Config = RobustJacobianEstimatorConfig

    def _clear(self) -> None:
        super()._clear()
        self._scale: float | None = None

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        super().initialize(q, s, J)
        self._scale = None

    initialize.__doc__ = LeastSquaresJacobianEstimator.initialize.__doc__

    def _solve(self, dq: np.ndarray, ds: np.ndarray, prior: np.ndarray, fit_offset: bool):
        c = self.config
        cap = None
        if c.max_scale_growth is not None and self._scale is not None:
            cap = c.max_scale_growth * self._scale
        # the samples and the prior are checked already
        J, diag = solve_jacobian_irls_unchecked(
            dq,
            ds,
            c.loss,
            c.tuning_constant,
            c.irls_iterations,
            1e-9,
            prior,
            prior,
            self._mu,
            fit_offset,
            max_scale=cap,
        )
        # Only a fit with spare inliers measures the scale (an exactly determined fit has
        # zero residuals). A noise level that jumps by more than the growth cap leaves the
        # estimate on its prior; the health check then asks for exploration, which resets
        # the scale.
        if float(diag.weights.sum()) >= diag.fit.rank + int(fit_offset) + 2:
            self._scale = diag.scale
        return J, diag
