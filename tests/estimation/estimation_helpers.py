"""Shared helpers for the Jacobian estimation tests (imported by the test modules)."""

from __future__ import annotations

import numpy as np

from uvservo.estimation import exploratory_jacobian
from uvservo_plugins.jacobian_estimators.broyden import BroydenJacobianEstimator
from uvservo_plugins.jacobian_estimators.kalman import KalmanJacobianEstimator
from uvservo_plugins.jacobian_estimators.least_squares import LeastSquaresJacobianEstimator
from uvservo_plugins.jacobian_estimators.rls import RlsJacobianEstimator
from uvservo_plugins.jacobian_estimators.robust import RobustJacobianEstimator

#: registry name -> (class, extra params); "kalman-full" is the literal (M n) filter
ESTIMATORS = {
    "broyden": (BroydenJacobianEstimator, {}),
    "least-squares": (LeastSquaresJacobianEstimator, {}),
    "robust": (RobustJacobianEstimator, {}),
    "rls": (RlsJacobianEstimator, {}),
    "kalman": (KalmanJacobianEstimator, {}),
    "kalman-full": (KalmanJacobianEstimator, {"covariance": "full"}),
}

#: max |J - A| after 300 exact samples, per estimator
RECOVERY_TOL = {
    "broyden": 1e-9,
    "least-squares": 1e-9,
    "robust": 1e-9,
    "rls": 1e-6,
    "kalman": 1e-9,
    "kalman-full": 1e-9,
}


def make_estimator(name: str, **params):
    cls, extra = ESTIMATORS[name]
    return cls(**{**extra, **params})


def linear_map(seed: int, M: int, n: int):
    """A random affine map ``s = A q + b`` and its ``A (M, n)``."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(M, n))
    b = rng.normal(size=M)
    return (lambda q: A @ q + b), A


def explore_and_initialize(est, f, q0, J_seed=None, delta=1e-3):
    """What the servo loop does at start: exploratory motions (eq. 7-8), then initialize."""
    samples = []

    def measure(q):
        s = f(q)
        samples.append((np.array(q, dtype=float), s))
        return s

    J_R = exploratory_jacobian(measure, q0, delta)
    for q, s in samples:
        est.update(q, s)
    est.initialize(q0, f(q0), J_R if J_seed is None else J_seed)
    return J_R


def random_walk(est, f, q, rng, steps, step_rad=0.01, outliers=None):
    """Feed ``steps`` samples along a random walk; ``outliers(rng, s) -> s`` corrupts some."""
    for _ in range(steps):
        q = q + step_rad * rng.normal(size=q.size)
        s = f(q)
        if outliers is not None:
            s = outliers(rng, s)
        est.update(q, s)
    return q
