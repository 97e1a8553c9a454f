"""Kernel-weighted, exponentially forgetting least-squares Jacobian estimator."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from uvservo.config import HealthConfig
from uvservo.errors import SingularJacobianError
from uvservo.estimation import JacobianHealth
from uvservo.interfaces import JacobianEstimator

from .kernel import kernel_jacobian_fit

__all__ = ["KernelLeastSquaresJacobianEstimatorConfig", "KernelLeastSquaresJacobianEstimator"]


class KernelLeastSquaresJacobianEstimatorConfig(HealthConfig):
    """Parameters of :class:`KernelLeastSquaresJacobianEstimator` (and the ``health_*`` ones of every estimator)."""

    bandwidth_rad: float = Field(
        0.03, gt=0, description="width h of the Gaussian kernel over joint distance: a sample h away weighs exp(-1/2)"
    )
    forgetting: float = Field(
        0.9, gt=0, le=1, description="a sample k updates old also weighs forgetting^k; 1: no forgetting"
    )
    memory_size: int = Field(100, ge=2, description="samples kept, the oldest dropped first")
    prior_weight: float = Field(
        1e-6, ge=0, description="Tikhonov weight toward the previous estimate, in units of one near, new secant"
    )
    min_relative_weight: float = Field(
        1e-6, gt=0, lt=1, description="secants weighing less than this fraction of the heaviest are left out"
    )
    min_joint_step_rad: float = Field(
        1e-9, ge=0, description="secants ||dq|| at or below this carry no information and are left out"
    )


class KernelLeastSquaresJacobianEstimator(JacobianEstimator):
    """Refits ``J`` at each new sample from the remembered ones, weighted by nearness in joints and in time.

    The built-in ``least-squares`` fits the samples within a hard joint-space
    radius, each secant weighing its squared length. This one weighs each
    secant to the new sample by a Gaussian kernel of its length, by
    ``forgetting^age`` and by ``1 / ||dq||^2`` (see
    :mod:`uvservo_example.kernel`): the estimate does not jump as samples
    cross a radius, short near secants are not drowned by long ones, and
    samples from a stretch of the path left behind fade out even when the
    arm comes back near them. Directions the weighted secants do not excite
    keep the previous estimate (the exploratory one at first).

    It asks for exploratory motions until initialised and whenever its
    :class:`~uvservo.estimation.JacobianHealth` tracker requests them (the
    ``health_*`` parameters); an invalid fit is rolled back.
    """

    Config = KernelLeastSquaresJacobianEstimatorConfig

    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run with ``n_joints`` joints and ``n_features`` features; forget every sample."""
        for label, value in (("n_joints", n_joints), ("n_features", n_features)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{type(self).__name__}.reset: {label} must be an integer >= 1, got {value!r}")
        self._n, self._m = int(n_joints), int(n_features)
        size = self.config.memory_size
        self._Q = np.empty((size, self._n))
        self._S = np.empty((size, self._m))
        self._taken = np.empty(size)  # the number of the update that filled each slot
        self._count = 0
        self._J: np.ndarray | None = None
        self._health = JacobianHealth.from_config(self.config)

    def _vector(self, x, size_attr: str, name: str, where: str) -> np.ndarray:
        if not hasattr(self, "_n"):
            raise RuntimeError(f"{type(self).__name__}.{where}: call reset(n_joints, n_features) first")
        size = getattr(self, size_attr)
        arr = np.asarray(x, dtype=float)
        if arr.shape != (size,) or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"{type(self).__name__}.{where}: {name} must be a finite ({size},) vector, got shape {arr.shape}"
            )
        return arr

    def update(self, q: np.ndarray, s: np.ndarray) -> None:
        """Remember a sample ``q (n,)`` rad, ``s (M,)`` and, once initialised, refit ``J`` at it."""
        q = self._vector(q, "_n", "q", "update")
        s = self._vector(s, "_m", "s", "update")
        size = len(self._Q)
        kept = min(self._count, size)
        if self._J is not None and kept:
            newest = (self._count - 1) % size
            self._health.observe(self._J, q - self._Q[newest], s - self._S[newest])
            c = self.config
            J = kernel_jacobian_fit(
                q - self._Q[:kept],
                s - self._S[:kept],
                self._count - self._taken[:kept],
                self._J,
                bandwidth_rad=c.bandwidth_rad,
                forgetting=c.forgetting,
                prior_weight=c.prior_weight,
                min_relative_weight=c.min_relative_weight,
                min_step_rad=c.min_joint_step_rad,
            )
            if J is not None:
                accepted = self._health.accept(J)
                if accepted is not None:
                    self._J = accepted
        slot = self._count % size
        self._Q[slot], self._S[slot], self._taken[slot] = q, s, self._count
        self._count += 1

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The estimate ``J (M, n)`` fitted at the newest sample (a copy); ``q (n,)`` rad is checked only."""
        self._vector(q, "_n", "q", "jacobian")
        if self._J is None:
            raise SingularJacobianError(
                f"{type(self).__name__} has no estimate yet: call initialize(q, s, J) with the exploratory Jacobian first"
            )
        return self._J.copy()

    def needs_exploration(self, q: np.ndarray) -> bool:
        """True until :meth:`initialize` has seeded the estimate, and while the health tracker asks."""
        self._vector(q, "_n", "q", "needs_exploration")
        return self._J is None or self._health.needs_exploration

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Seed with the exploratory Jacobian ``J (M, n)`` measured at ``q (n,)``, ``s (M,)``."""
        self._vector(q, "_n", "q", "initialize")
        self._vector(s, "_m", "s", "initialize")
        J = np.array(J, dtype=float)
        if J.shape != (self._m, self._n):
            raise ValueError(f"{type(self).__name__}.initialize: J must have shape ({self._m}, {self._n}), got {J.shape}")
        if not np.all(np.isfinite(J)) or not np.any(J):
            raise SingularJacobianError(
                f"{type(self).__name__}.initialize: the exploratory Jacobian must be finite and nonzero"
            )
        self._health.start(J)
        self._J = J
