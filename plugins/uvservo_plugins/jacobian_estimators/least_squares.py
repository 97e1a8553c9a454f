"""Local least-squares Jacobian estimator over a joint-space neighbourhood (paper eq. 6, L2)."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator
from scipy.linalg import blas

from uvservo.config import HealthConfig
from uvservo.errors import ConfigError
from uvservo.estimation.checks import as_vector, check_sizes
from uvservo.estimation.health import jacobian_validity
from uvservo.estimation.least_squares import LstsqDiagnostics, solve_jacobian_lstsq_unchecked
from uvservo.estimation.broyden import broyden_update_unchecked
from uvservo.estimation.memory import SampleMemory

from ._base import SizedJacobianEstimator

__all__ = ["LeastSquaresJacobianEstimatorConfig", "LeastSquaresJacobianEstimator"]


class LeastSquaresJacobianEstimatorConfig(HealthConfig):
    """Parameters of :class:`LeastSquaresJacobianEstimator`."""

    radius_rad: float = Field(0.1, gt=0, description="neighbourhood radius r in joint space, radians")
    min_neighbours: int = Field(
        3, ge=1, description="neighbours besides the query needed for a fit; fewer keep the previous estimate"
    )
    memory_size: int = Field(500, ge=2, description="samples kept, oldest evicted first; must be >= n_joints + 1")
    regularization_rad2: float = Field(
        1e-8,
        ge=0,
        description="Tikhonov weight mu (rad^2) toward the prior estimate; 0 = minimum-norm correction "
        "(exact along excited directions)",
    )
    prior: Literal["previous", "exploratory"] = Field(
        "previous", description="prior kept on unexcited directions: the previous estimate or the exploratory one"
    )
    anchor: Literal["query", "affine"] = Field(
        "query",
        description="'query': differences to the newest sample as in eq. 6; 'affine': also fit an intercept, "
        "so the newest sample is an ordinary sample",
    )
    rebuild_every: int | None = Field(
        None,
        ge=1,
        description="unindexed recent samples before the recent KD-tree is rebuilt (default 64); up to 4 times as "
        "many live samples are scanned without an index",
    )
    forget_on_reexplore: bool = Field(
        True,
        description="when re-initialised after a health request, drop the samples taken before the request "
        "(they describe the map that stopped predicting)",
    )
    secant_fallback: bool = Field(
        True,
        description="when a step leaves fewer than min_neighbours samples within radius_rad, update J by the "
        "rank-one secant of that step (Broyden) instead of keeping the previous estimate",
    )
    min_joint_step_rad: float = Field(
        1e-9, ge=0, description="neighbours closer than this to the query, radians, carry no information"
    )
    noisy_radius_rad: float = Field(
        0.3,
        gt=0,
        description="with feature noise measured at teaching: the neighbourhood radius is the larger of this and "
        "radius_rad (more samples average the noise out)",
    )
    noisy_regularization_rad2: float = Field(
        0.1,
        ge=0,
        description="with feature noise measured at teaching: the Tikhonov weight is the larger of this and "
        "regularization_rad2 (the estimate moves only as far as samples well above the noise push it); "
        "the anchor is then 'affine', so the newest sample's noise does not enter every difference",
    )

    @model_validator(mode="after")
    def _check_neighbours(self):
        if self.min_neighbours > self.memory_size - 1:
            raise ValueError(
                f"min_neighbours must be <= memory_size - 1 = {self.memory_size - 1}, got {self.min_neighbours}"
            )
        return self


class LeastSquaresJacobianEstimator(SizedJacobianEstimator):
    """Fits ``J`` to the remembered samples within ``radius_rad`` of each new sample (eq. 6, L2).

    Every sample goes to a bounded :class:`~uvservo.estimation.memory.SampleMemory`
    (including the exploratory ones). After :meth:`initialize`, each
    :meth:`update` refits ``J`` at the new sample from its neighbourhood,
    regularised toward the prior so directions the neighbourhood does not
    excite keep the prior. :meth:`jacobian` at the newest sample returns that
    fit; elsewhere it fits an affine model over the neighbourhood of ``q``.
    """

    Config = LeastSquaresJacobianEstimatorConfig

    def __init__(self, config: LeastSquaresJacobianEstimatorConfig | None = None, **params):
        # error-message prefixes of the per-step checks, built once
        self._where_update = f"{type(self).__name__}.update"
        self._where_jacobian = f"{type(self).__name__}.jacobian"
        self._memory: SampleMemory | None = None
        super().__init__(config, **params)

    def _clear(self) -> None:
        c = self.config
        self._radius, self._mu, self._affine = c.radius_rad, c.regularization_rad2, c.anchor == "affine"
        self._ref_q: np.ndarray | None = None
        self._ref_s: np.ndarray | None = None
        self._J_explore: np.ndarray | None = None
        self._q_at: np.ndarray | None = None
        self._stale_before: int | None = None
        self.last_diagnostics: LstsqDiagnostics | None = None
        super()._clear()

    @property
    def memory(self) -> SampleMemory | None:
        """The sample memory (None before reset)."""
        return self._memory

    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run with ``n_joints`` joints and ``n_features`` features; forget everything."""
        name = type(self).__name__
        n, m = check_sizes(f"{name}.reset", n_joints, n_features)
        if self.config.memory_size < n + 1:
            raise ConfigError(
                f"{name}.memory_size must be >= n_joints + 1 = {n + 1} for {n} joints, got {self.config.memory_size}"
            )
        self._memory = SampleMemory(n, m, self.config.memory_size, rebuild_every=self.config.rebuild_every)
        super().reset(n, m)

    # ------------------------------------------------------------ fitting

    def _solve(self, dq: np.ndarray, ds: np.ndarray, prior: np.ndarray, fit_offset: bool):
        """Fit ``J`` to neighbour differences; subclasses change the cost.

        ``dq (K, n)`` and ``ds (K, M)`` are finite (checked on the way in) and
        ``prior (M, n)`` is the current or exploratory estimate.
        """
        # dq and ds are this fit's own arrays, and J is never modified in place: the residual can wait until read
        return solve_jacobian_lstsq_unchecked(
            dq, ds, None, prior, self._mu, fit_offset, 1e-10, self.last_diagnostics, True
        )

    def _fit(self, q_c: np.ndarray, s_c: np.ndarray | None):
        """Fit at ``q_c``; with ``s_c`` None (no sample there) the fit is affine."""
        c = self.config
        memory = self._memory
        radius = self._radius
        _, slots, dist, diff = memory.neighbourhood_unchecked(q_c, radius)
        # ||q_c - q_p|| as the memory measured it; the query sample itself is at 0
        informative = dist > c.min_joint_step_rad
        n_informative = int(np.count_nonzero(informative))
        if n_informative < c.min_neighbours:
            return None, None
        fit_offset = s_c is None or self._affine
        if not fit_offset and n_informative < slots.size:
            if n_informative == slots.size - 1 and not informative[-1]:
                # the usual case: only the query sample itself, the newest, is at ~0
                slots, diff = slots[:-1], diff[:-1]
            else:
                slots = slots.compress(informative)
                diff = diff.compress(informative, axis=0)
        dq = np.negative(diff, out=diff)  # q_c - q_p, exactly
        ds = memory.s_buffer.take(slots, axis=0)
        if self._ref_q is not None and self._ref_may_be_near(q_c, radius):
            near = np.einsum("ij,ij->i", q_c - self._ref_q, q_c - self._ref_q) < radius**2
            if near.any():
                dq = np.concatenate([dq, q_c - self._ref_q[near]])
                ds = np.concatenate([ds, self._ref_s[near]])
        # with an intercept, s_c is absorbed by it: fit to -S
        ds = np.negative(ds, out=ds) if s_c is None else np.subtract(s_c, ds, out=ds)
        prior = self._J if c.prior == "previous" else self._J_explore
        return self._solve(dq, ds, prior, fit_offset)

    def _ref_may_be_near(self, q_c: np.ndarray, radius: float) -> bool:
        """False when no reference sample can be within ``radius`` of ``q_c`` (their bounding ball is too far)."""
        d = q_c - self._ref_centre
        # |q_c - q_ref| >= |q_c - centre| - |q_ref - centre|; the slack keeps rounding from deciding
        return math.sqrt(float(d.dot(d))) < (radius + self._ref_reach) * (1.0 + 1e-9) + 1e-12

    # ------------------------------------------------------------ interface

    def update(self, q: np.ndarray, s: np.ndarray) -> None:
        """Store a sample ``q (n,)`` rad, ``s (M,)`` and, once initialised, refit at it."""
        n, m = self._n, self._m
        if n is None:
            self._sizes("update")
        where = self._where_update
        q = as_vector(q, n, "q", where)
        s = as_vector(s, m, "s", where)
        memory = self._memory
        secant = None
        J = self._J
        min_step = self.config.min_joint_step_rad
        if J is not None and len(memory):
            slot = (memory.next_seq - 1) % memory.capacity
            dq = q - memory.q_buffer[slot]
            if float(blas.dnrm2(dq)) > min_step:
                ds = s - memory.s_buffer[slot]
                self._health.observe(J, dq, ds)
                secant = (dq, ds)
        memory.add_unchecked(q, s)
        if J is None:
            return
        J_new, diag = self._fit(q, s)
        self._q_at = q
        health = self._health
        if J_new is not None:
            self.last_diagnostics = diag
            health.observe_condition(diag.condition)
        elif secant is not None and self.config.secant_fallback:
            # a step longer than the radius leaves no neighbours: fold in the
            # one difference there is, as Broyden does, rather than keep a stale J
            J_new = broyden_update_unchecked(J, *secant, 1.0, min_step)
        if J_new is not None:
            accepted = health.accept(J_new)
            if accepted is not None:
                self._J = accepted
        if health.reason is not None and self._stale_before is None:
            self._stale_before = memory.next_seq

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Estimate ``J (M, n)`` at ``q (n,)`` rad (a copy)."""
        n = self._n
        if n is None:
            self._sizes("jacobian")
        q_at = self._q_at
        # the control loop asks at the sample it just fed, the very same array: checked then
        if q is not q_at:
            q = as_vector(q, n, "q", self._where_jacobian)
        if self._J is None:
            raise self._no_estimate()
        if q_at is None or q is q_at or (q == q_at).all():
            return self._J.copy()
        # away from the newest sample there is no s(q): fit an affine model over N(q)
        J_here, _ = self._fit(q, None)
        if J_here is None or jacobian_validity(J_here, min_rank=self._health.min_rank) is not None:
            return self._J.copy()
        return J_here

    def needs_exploration(self, q: np.ndarray) -> bool:
        """True before :meth:`initialize` and while the health tracker requests it."""
        if q is not self._q_at:  # the sample just fed was checked by update
            return super().needs_exploration(q)
        return self._J is None or self._health.reason is not None

    def set_noise(self, feature_noise: np.ndarray) -> None:
        """The feature noise ``(M,)`` of one sample; nonzero noise widens the fit (``noisy_*`` settings)."""
        super().set_noise(feature_noise)
        c = self.config
        if self._noise is None:
            self._radius, self._mu, self._affine = c.radius_rad, c.regularization_rad2, c.anchor == "affine"
        else:
            self._radius = max(c.radius_rad, c.noisy_radius_rad)
            self._mu = max(c.regularization_rad2, c.noisy_regularization_rad2)
            self._affine = True

    def add_reference_samples(self, q: np.ndarray, s: np.ndarray) -> None:
        """Samples ``q (K, n)``, ``s (K, M)`` measured at teaching (averaged frames); they join every fit within reach and are never evicted."""
        n, m = self._sizes("add_reference_samples")
        q = np.asarray(q, dtype=float).reshape(-1, n)
        s = np.asarray(s, dtype=float).reshape(-1, m)
        self._ref_q = q if self._ref_q is None else np.concatenate([self._ref_q, q])
        self._ref_s = s if self._ref_s is None else np.concatenate([self._ref_s, s])
        # their bounding ball, to skip the distance test when a query is far from all of them
        if len(self._ref_q):
            self._ref_centre = self._ref_q.mean(axis=0)
            offsets = self._ref_q - self._ref_centre
            self._ref_reach = float(np.sqrt(np.einsum("ij,ij->i", offsets, offsets)).max())
        else:
            self._ref_centre, self._ref_reach = np.zeros(n), -math.inf

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Seed with the exploratory Jacobian ``J (M, n)`` measured at ``q (n,)``, ``s (M,)``.

        The sample ``(q, s)`` joins the memory unless it is already the newest.
        """
        q, s, J = self._start_seed(q, s, J)
        if self._stale_before is not None and self.config.forget_on_reexplore:
            self._memory.discard_before(self._stale_before)
        self._stale_before = None
        last = self._memory.last()
        if last is None or not (np.array_equal(last[0], q) and np.array_equal(last[1], s)):
            self._memory.add(q, s)
        self._J = J.copy()
        self._J_explore = J.copy()
        self._q_at = q
