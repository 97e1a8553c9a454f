"""Shared machinery of the built-in Jacobian estimators (not components).

:class:`RunSizedJacobianEstimator` holds the run's sizes, which every
estimator sets in :meth:`reset`; :class:`SizedJacobianEstimator` adds the
health tracker of the learning estimators; :class:`RecursiveJacobianEstimator`
adds what ``broyden``, ``rls`` and ``kalman`` share: each starts from the
exploratory Jacobian and folds in one sample difference at a time, differing
only in the update. The calibrated baselines build on the first.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from uvservo.errors import SingularJacobianError
from uvservo.estimation.checks import as_vector, check_seed_jacobian, check_sizes
from uvservo.estimation.health import JacobianHealth
from uvservo.interfaces import JacobianEstimator

__all__ = ["RunSizedJacobianEstimator", "SizedJacobianEstimator", "RecursiveJacobianEstimator"]


class RunSizedJacobianEstimator(JacobianEstimator):
    """The run's sizes, set by :meth:`reset`, and the checks of samples against them.

    Subclasses may extend :meth:`_setup` (state built once from the config),
    :meth:`_clear` (what a run forgets) and :meth:`_check_run` (sizes a run
    may not have).
    """

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self._setup()
        self._n: int | None = None
        self._m: int | None = None
        self._clear()

    def _setup(self) -> None:
        """Build what depends on the config alone (hook for subclasses)."""

    def _clear(self) -> None:
        """Forget the run (hook for subclasses)."""

    def _check_run(self, n_joints: int, n_features: int) -> None:
        """Refuse a run of these sizes (hook for subclasses)."""

    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run with ``n_joints`` joints and ``n_features`` features; forget everything."""
        n, m = check_sizes(f"{type(self).__name__}.reset", n_joints, n_features)
        self._check_run(n, m)
        self._n, self._m = n, m
        self._clear()

    def _sizes(self, where: str) -> tuple[int, int]:
        if self._n is None:
            raise RuntimeError(f"{type(self).__name__}.{where}: call reset(n_joints, n_features) first")
        return self._n, self._m

    def _check_q(self, q, where: str) -> np.ndarray:
        """``q (n,)`` checked against the run's joints."""
        n, _ = self._sizes(where)
        return as_vector(q, n, "q", f"{type(self).__name__}.{where}")

    def _check_sample(self, q, s, where: str) -> tuple[np.ndarray, np.ndarray]:
        """``q (n,)`` and ``s (M,)`` checked against the run's sizes."""
        n, m = self._sizes(where)
        where = f"{type(self).__name__}.{where}"
        return as_vector(q, n, "q", where), as_vector(s, m, "s", where)


class SizedJacobianEstimator(RunSizedJacobianEstimator):
    """The run's sizes, the health tracker, and the no-estimate error."""

    def _setup(self) -> None:
        self._health = JacobianHealth.from_config(self.config)

    def _clear(self) -> None:
        self._J: np.ndarray | None = None
        self._noise: np.ndarray | None = None
        self._health.reset()
        self._health.set_noise(None)

    @property
    def health(self) -> JacobianHealth:
        """The estimate's health tracker (read it, do not drive it)."""
        return self._health

    def _no_estimate(self) -> SingularJacobianError:
        return SingularJacobianError(
            f"{type(self).__name__} has no estimate yet: call initialize(q, s, J) with the "
            "exploratory Jacobian (eq. 7-8) first"
        )

    def set_noise(self, feature_noise: np.ndarray) -> None:
        """The feature noise ``(M,)`` of one sample: predictions are judged against it (see the health tracker)."""
        _, m = self._sizes("set_noise")
        noise = as_vector(feature_noise, m, "feature_noise", f"{type(self).__name__}.set_noise")
        self._noise = noise if np.any(noise > 0) else None
        self._health.set_noise(self._noise)

    def needs_exploration(self, q: np.ndarray) -> bool:
        """True before :meth:`initialize` and while the health tracker requests it."""
        self._check_q(q, "needs_exploration")
        return self._J is None or self._health.needs_exploration

    def _start_seed(self, q, s, J) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q (n,)``, ``s (M,)`` and the exploratory ``J (M, n)`` of :meth:`initialize`, checked; the health
        tracker started from ``J``."""
        q, s = self._check_sample(q, s, "initialize")
        n, m = self._sizes("initialize")
        J = check_seed_jacobian(J, (m, n), f"{type(self).__name__}.initialize")
        self._health.start(J)
        return q, s, J


class RecursiveJacobianEstimator(SizedJacobianEstimator):
    """One update per sample difference from the exploratory seed.

    Subclasses implement :meth:`_step` (one update from ``dq``, ``ds``) and
    may extend :meth:`_clear` and :meth:`_seed` for their own state. The
    config must have ``min_joint_step_rad`` and the health fields.
    """

    def _clear(self) -> None:
        self._q_prev: np.ndarray | None = None
        self._s_prev: np.ndarray | None = None
        super()._clear()

    def update(self, q: np.ndarray, s: np.ndarray) -> None:
        """Feed a sample: joints ``q (n,)`` rad, features ``s (M,)``."""
        q, s = self._check_sample(q, s, "update")
        if self._J is None or self._q_prev is None:
            self._q_prev, self._s_prev = q, s
            return
        dq = q - self._q_prev
        if float(np.linalg.norm(dq)) <= self.config.min_joint_step_rad:
            return
        ds = s - self._s_prev
        self._health.observe(self._J, dq, ds)
        self._step(dq, ds)
        self._q_prev, self._s_prev = q, s

    @abstractmethod
    def _step(self, dq: np.ndarray, ds: np.ndarray) -> None:
        """Fold ``J dq ~ ds`` into the estimate (through ``self._health.accept``)."""

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The current estimate ``J (M, n)`` (a copy); ``q (n,)`` rad is checked only."""
        self._check_q(q, "jacobian")
        if self._J is None:
            raise self._no_estimate()
        return self._J.copy()

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Seed with the exploratory Jacobian ``J (M, n)`` measured at ``q (n,)``, ``s (M,)``."""
        q, s, J = self._start_seed(q, s, J)
        self._J = J.copy()
        self._seed(self._J)
        self._q_prev, self._s_prev = q, s

    def _seed(self, J: np.ndarray) -> None:
        """Reset the subclass's own state for a new exploratory seed ``J``."""
