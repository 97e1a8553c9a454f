"""Online Jacobian estimation: pure functions over numpy arrays.

One topic per module:

- :mod:`~uvservo.estimation.exploratory` -- reference Jacobian from orthogonal
  exploratory motions and the error ``nu`` (paper eq. 7-9);
- :mod:`~uvservo.estimation.broyden` -- rank-one Broyden update;
- :mod:`~uvservo.estimation.rls` -- recursive least squares with forgetting;
- :mod:`~uvservo.estimation.least_squares` -- local L2 fit, eq. 6;
- :mod:`~uvservo.estimation.robust` -- local M-estimator fit (IRLS), eq. 6;
- :mod:`~uvservo.estimation.kalman` -- random-walk Kalman filter on ``vec(J)``;
- :mod:`~uvservo.estimation.memory` -- bounded sample memory, KD-tree queries;
- :mod:`~uvservo.estimation.health` -- when an estimate needs re-exploration.

Shapes: joints ``q (n,)`` rad, features ``s (M,)``, Jacobians ``J (M, n)``;
sample differences are rows, ``dq (K, n)`` and ``ds (K, M)``.

The functions check their inputs, except the ``*_unchecked`` ones
(``solve_jacobian_lstsq_unchecked``, ``solve_jacobian_irls_unchecked``,
``broyden_update_unchecked``): the
fast path for callers that check their samples once, as the estimator
components do, and fit at every servo step.

Nothing here imports pydantic or the config layer: thresholds are plain
arguments (the estimators' pydantic config of them is
:class:`uvservo.config.HealthConfig`).
"""

from uvservo.estimation.broyden import broyden_update, broyden_update_unchecked
from uvservo.estimation.exploratory import exploratory_jacobian, jacobian_error
from uvservo.estimation.health import (
    JacobianHealth,
    jacobian_rank,
    jacobian_validity,
    relative_prediction_error,
)
from uvservo.estimation.kalman import kalman_jacobian_update, kalman_measurement_matrix
from uvservo.estimation.least_squares import (
    LstsqDiagnostics,
    neighbourhood_differences,
    solve_jacobian_lstsq,
    solve_jacobian_lstsq_unchecked,
)
from uvservo.estimation.memory import SampleMemory
from uvservo.estimation.rls import rls_update
from uvservo.estimation.robust import (
    HUBER_TUNING,
    TUKEY_TUNING,
    RobustDiagnostics,
    huber_weights,
    mad_scale,
    solve_jacobian_irls,
    solve_jacobian_irls_unchecked,
    tukey_weights,
)

__all__ = [
    "exploratory_jacobian",
    "jacobian_error",
    "broyden_update",
    "broyden_update_unchecked",
    "rls_update",
    "LstsqDiagnostics",
    "neighbourhood_differences",
    "solve_jacobian_lstsq",
    "solve_jacobian_lstsq_unchecked",
    "HUBER_TUNING",
    "TUKEY_TUNING",
    "RobustDiagnostics",
    "huber_weights",
    "tukey_weights",
    "mad_scale",
    "solve_jacobian_irls",
    "solve_jacobian_irls_unchecked",
    "kalman_measurement_matrix",
    "kalman_jacobian_update",
    "SampleMemory",
    "JacobianHealth",
    "relative_prediction_error",
    "jacobian_rank",
    "jacobian_validity",
]

