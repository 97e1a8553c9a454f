"""Shared machinery of the built-in Jacobian estimators (not components).

:class:`SizedJacobianEstimator` holds the run's sizes and the health
tracker; :class:`RecursiveJacobianEstimator` adds what ``broyden``, ``rls``
and ``kalman`` share: each starts from the exploratory Jacobian and folds in
one sample difference at a time, differing only in the update.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from uvservo.errors import SingularJacobianError
from uvservo.estimation.checks import as_vector, check_seed_jacobian, check_sizes
from uvservo.estimation.health import JacobianHealth
from uvservo.interfaces import JacobianEstimator

__all__ = ["SizedJacobianEstimator", "RecursiveJacobianEstimator"]


class SizedJacobianEstimator(JacobianEstimator):
    """Sizes set by :meth:`reset`, the health tracker, and the no-estimate error."""

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self._health = JacobianHealth.from_config(self.config)
        self._n: int | None = None
        self._m: int | None = None
        self._clear()

    def _clear(self) -> None:
        self._J: np.ndarray | None = None
        self._noise: np.ndarray | None = None
        self._health.reset()
        self._health.set_noise(None)

    @property
    def health(self) -> JacobianHealth:
        """The estimate's health tracker (read it, do not drive it)."""
        return self._health

    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run with ``n_joints`` joints and ``n_features`` features; forget everything."""
        self._n, self._m = check_sizes(f"{type(self).__name__}.reset", n_joints, n_features)
        self._clear()

    def _sizes(self, where: str) -> tuple[int, int]:
        if self._n is None:
            raise RuntimeError(f"{type(self).__name__}.{where}: call reset(n_joints, n_features) first")
        return self._n, self._m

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
        n, _ = self._sizes("needs_exploration")
        as_vector(q, n, "q", f"{type(self).__name__}.needs_exploration")
        return self._J is None or self._health.needs_exploration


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
        n, m = self._sizes("update")
        where = f"{type(self).__name__}.update"
        q = as_vector(q, n, "q", where)
        s = as_vector(s, m, "s", where)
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
        n, _ = self._sizes("jacobian")
        as_vector(q, n, "q", f"{type(self).__name__}.jacobian")
        if self._J is None:
            raise self._no_estimate()
        return self._J.copy()

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Seed with the exploratory Jacobian ``J (M, n)`` measured at ``q (n,)``, ``s (M,)``."""
        n, m = self._sizes("initialize")
        where = f"{type(self).__name__}.initialize"
        q = as_vector(q, n, "q", where)
        s = as_vector(s, m, "s", where)
        J = check_seed_jacobian(J, (m, n), where)
        self._health.start(J)
        self._J = J.copy()
        self._seed(self._J)
        self._q_prev, self._s_prev = q, s

    def _seed(self, J: np.ndarray) -> None:
        """Reset the subclass's own state for a new exploratory seed ``J``."""
