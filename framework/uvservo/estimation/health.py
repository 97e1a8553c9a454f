"""Jacobian health: when an online estimate should not be trusted.

Every estimator feeds each new sample through a :class:`JacobianHealth`:

(a) before updating, the sample's relative prediction error
    ``||ds - J dq|| / ||ds||`` against the current estimate;
(b) the conditioning of the samples the estimate rests on (optional);
(c) after updating, the validity of the new estimate (finite, not all
    zero, no lower rank than the trusted estimate it started from).

It asks for exploration (eq. 7-8) when the prediction error exceeds a
threshold for ``patience`` consecutive samples, when the conditioning stays
above a bound as long, or when an estimate is invalid; an invalid estimate
is replaced by the last good one (rollback). A request stays up until the
estimator is re-initialised with :meth:`JacobianHealth.start`.

The thresholds are plain arguments; the pydantic fields an estimator's
config holds them in are :class:`uvservo.config.HealthConfig`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import blas, lapack

__all__ = [
    "JacobianHealth",
    "relative_prediction_error",
    "jacobian_rank",
    "jacobian_validity",
]


def relative_prediction_error(J: np.ndarray, dq: np.ndarray, ds: np.ndarray) -> float:
    """``||ds - J dq|| / ||ds||`` for ``J (M, n)``, ``dq (n,)`` rad, ``ds (M,)``.

    ``0`` when both are zero, ``inf`` when only ``ds`` is.
    """
    return _relative_error(float(np.linalg.norm(ds - J @ dq)), float(np.linalg.norm(ds)))


def _relative_error(resid: float, norm: float) -> float:
    if norm == 0.0:
        return 0.0 if resid == 0.0 else float("inf")
    return resid / norm


#: a full-rank certificate (below) must show ``sigma_min / ||J||_F`` at least this
#: far above ``rank_tol``; the Gram matrix it rests on is only accurate to ~1e-14
_CERTIFICATE_MARGIN = 1e4
#: sqrt of a generous unit roundoff: ``fl(J^T J)`` and its Cholesky factor are within
#: ``(M + n^2) eps ||J||_F^2`` of ``J^T J``, which moves ``sigma_min`` by at most the root
_GRAM_ROUNDING = math.sqrt(4.0 * np.finfo(float).eps)


def _full_rank_certified(J: np.ndarray, rank_tol: float) -> bool:
    """True only if ``J (M, n)``, ``M >= n``, surely has all ``n`` singular values above ``rank_tol * sigma_max``.

    ``J^T J = R^T R`` (Cholesky) and ``sigma_min(J) = 1 / ||R^-1||_2 >= 1 / ||R^-1||_F``,
    ``sigma_max(J) <= ||J||_F``: a lower bound on ``sigma_min / sigma_max`` from
    two tiny factorisations instead of an SVD, required to clear the SVD's
    cutoff by a factor ``1e4``, so the SVD would count every singular value.
    False means "not certified", and the caller falls back to the SVD.
    """
    # BLAS and LAPACK directly: J^T J (upper triangle, Fortran order) and the norms without
    # numpy's per-call overhead, and without floating-point warnings should a huge J overflow
    # (such a J is simply not certified)
    R, info = lapack.dpotrf(blas.dsyrk(1.0, J.T), lower=0, clean=1, overwrite_a=1)
    if info != 0:
        return False
    Rinv, info = lapack.dtrtri(R, lower=0, overwrite_c=1)
    if info != 0:
        return False
    fro = float(blas.dnrm2(J.ravel()))
    inv_norm = float(blas.dnrm2(Rinv.ravel(order="K")))
    # a non-finite J has a non-finite norm (the BLAS norm propagates nan and inf); a huge
    # one overflows somewhere above: neither is certified
    if not (math.isfinite(fro) and 0.0 < inv_norm < math.inf):
        return False
    # sigma_min(J) >= 1 / ||R^-1||_F, less what the rounding of J^T J and of its factor can move it
    lower = 1.0 / inv_norm - _GRAM_ROUNDING * math.sqrt(J.shape[0] + J.shape[1] ** 2) * fro
    return lower > _CERTIFICATE_MARGIN * max(rank_tol, 1e-10) * fro


def jacobian_rank(J: np.ndarray, rank_tol: float = 1e-10) -> int:
    """Singular values of a finite ``J (M, n)`` above ``rank_tol * sigma_max``."""
    J = np.asarray(J, dtype=float)
    if J.ndim == 2 and J.shape[0] >= J.shape[1] > 0 and _full_rank_certified(J, rank_tol):
        return J.shape[1]
    return _svd_rank(J, rank_tol)


def _svd_rank(J: np.ndarray, rank_tol: float) -> int:
    sv = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(sv > rank_tol * sv[0])) if sv.size and sv[0] > 0 else 0


def jacobian_validity(J: np.ndarray, rank_tol: float = 1e-10, min_rank: int | None = None) -> str | None:
    """Why ``J (M, n)`` is unusable, or None when it is finite, nonzero and of rank ``>= min_rank``.

    ``min_rank`` defaults to ``min(M, n)`` (full rank); the rank counts
    singular values above ``rank_tol * sigma_max``.
    """
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        return f"shape {J.shape} is not (M, n)"
    need = min(J.shape) if min_rank is None else int(min_rank)
    if J.shape[0] >= J.shape[1] > 0 and need <= J.shape[1] and _full_rank_certified(J, rank_tol):
        return None  # certified full rank, hence also finite (J^T J is) and nonzero
    if not np.isfinite(J).all():
        return "estimate is not finite"
    if not J.any():
        return "estimate is all zero"
    rank = _svd_rank(J, rank_tol)
    if rank < need:
        return f"estimate has rank {rank} < {need}"
    return None


class JacobianHealth:
    """Tracks an estimator's predictions and decides when it needs exploration.

    Parameters
    ----------
    max_relative_error : float or None
        Prediction-error threshold; None disables the prediction check.
    patience : int
        Consecutive failing samples that raise a request.
    min_feature_step : float
        Samples with ``||ds|| <= min_feature_step`` are not judged.
    max_condition : float or None
        Conditioning bound; None disables the check.
    rank_tol : float
        Relative singular-value cutoff for the rank test.
    """

    def __init__(
        self,
        max_relative_error: float | None = 0.5,
        patience: int = 3,
        min_feature_step: float = 1e-9,
        max_condition: float | None = None,
        rank_tol: float = 1e-10,
    ):
        if max_relative_error is not None and not max_relative_error > 0:
            raise ValueError(f"JacobianHealth: max_relative_error must be > 0 or None, got {max_relative_error}")
        if int(patience) != patience or patience < 1:
            raise ValueError(f"JacobianHealth: patience must be an integer >= 1, got {patience!r}")
        if not min_feature_step >= 0:
            raise ValueError(f"JacobianHealth: min_feature_step must be >= 0, got {min_feature_step}")
        if max_condition is not None and not max_condition > 1:
            raise ValueError(f"JacobianHealth: max_condition must be > 1 or None, got {max_condition}")
        self.max_relative_error = max_relative_error
        self.patience = int(patience)
        self.min_feature_step = float(min_feature_step)
        self.max_condition = max_condition
        self.rank_tol = float(rank_tol)
        self.reset()

    @classmethod
    def from_config(cls, config) -> "JacobianHealth":
        """Build from the ``health_*`` fields of an estimator config.

        ``config`` is any object with the attributes ``health_max_relative_error``,
        ``health_patience``, ``health_min_feature_step`` and ``health_max_condition``,
        such as a :class:`uvservo.config.HealthConfig`.
        """
        return cls(
            max_relative_error=config.health_max_relative_error,
            patience=config.health_patience,
            min_feature_step=config.health_min_feature_step,
            max_condition=config.health_max_condition,
        )

    def set_noise(self, feature_noise: np.ndarray | None) -> None:
        """Judge predictions against the feature noise ``(M,)`` of one sample (None or zeros: noise-free).

        A sample difference then carries noise of energy ``2 sum(noise^2)``:
        the prediction error counts only the residual energy beyond it (with a
        three-sigma margin), relative to the difference's energy beyond it,
        and a difference whose energy does not clear the noise is not judged.
        """
        noise = None if feature_noise is None else np.asarray(feature_noise, dtype=float)
        if noise is None or not np.any(noise > 0):
            self._noise_energy = None
            return
        var = 2.0 * noise**2
        self._noise_energy = float(var.sum())
        self._noise_margin = 3.0 * math.sqrt(2.0 * float((var**2).sum()))

    def reset(self) -> None:
        """Forget everything: no good estimate, no request."""
        self.last_good: np.ndarray | None = None
        self.last_error: float | None = None
        self.last_condition: float | None = None
        self.error_streak = 0
        self.condition_streak = 0
        self.reason: str | None = None
        self.min_rank: int | None = None
        if not hasattr(self, "_noise_energy"):
            self._noise_energy: float | None = None

    def start(self, J: np.ndarray) -> None:
        """Begin from a trusted estimate ``J (M, n)`` (e.g. the exploratory Jacobian).

        Later estimates must keep at least its rank: features that cannot
        see a joint do not make every update invalid.
        """
        self.reset()
        J = np.asarray(J, dtype=float)
        problem = jacobian_validity(J, self.rank_tol, min_rank=1)
        if problem is not None:
            raise ValueError(f"JacobianHealth.start: the starting estimate is unusable: {problem}")
        self.min_rank = jacobian_rank(J, self.rank_tol)
        self.last_good = J.copy()

    @property
    def needs_exploration(self) -> bool:
        """Whether the estimate should be replaced by an exploratory one."""
        return self.reason is not None

    def _raise(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason

    def _after_failure(self, streak: int, what: str, value: float, bound: float) -> None:
        """Raise a request once ``streak`` consecutive samples have failed a check (``value > bound``)."""
        if streak >= self.patience:
            self._raise(f"{what} {value:.3g} > {bound:g} for {streak} consecutive samples")

    def observe(self, J: np.ndarray, dq: np.ndarray, ds: np.ndarray) -> float | None:
        """Judge how ``J (M, n)`` predicted a new sample ``(dq (n,), ds (M,))``.

        Call before updating ``J`` with that sample. Returns the relative
        prediction error, or None when the sample is too small to judge.
        """
        # BLAS norms: this runs on every estimator step
        norm = float(blas.dnrm2(ds))
        if norm <= self.min_feature_step:
            return None
        if self._noise_energy is None:
            err = _relative_error(float(blas.dnrm2(ds - J @ dq)), norm)
        else:
            signal = norm * norm - self._noise_energy
            if signal <= self._noise_margin:
                return None
            resid = float(blas.dnrm2(ds - J @ dq))
            err = math.sqrt(max(0.0, resid * resid - self._noise_energy - self._noise_margin) / signal)
        self.last_error = err
        if self.max_relative_error is None:
            return err
        if err > self.max_relative_error:
            self.error_streak += 1
            self._after_failure(self.error_streak, "relative prediction error", err, self.max_relative_error)
        else:
            self.error_streak = 0
        return err

    def observe_condition(self, condition: float) -> None:
        """Record the condition number of the samples behind the estimate."""
        self.last_condition = float(condition)
        if self.max_condition is None:
            return
        if not condition <= self.max_condition:
            self.condition_streak += 1
            self._after_failure(self.condition_streak, "sample condition number", condition, self.max_condition)
        else:
            self.condition_streak = 0

    def accept(self, J: np.ndarray) -> np.ndarray | None:
        """Check a new estimate ``J (M, n)``; return the estimate to use.

        A valid ``J`` is returned (and remembered as the last good one while
        predictions are within threshold). An invalid one raises a request
        and is rolled back: the last good estimate is returned (None if
        there is none).
        """
        problem = jacobian_validity(J, self.rank_tol, self.min_rank)
        if problem is not None:
            self._raise(problem)
            return None if self.last_good is None else self.last_good.copy()
        if self.error_streak == 0:
            self.last_good = J.copy() if type(J) is np.ndarray and J.dtype == np.float64 else np.array(J, dtype=float)
        return J

