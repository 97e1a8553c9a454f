"""Input checks shared by the estimation functions and the estimator components.

Every check raises ``ValueError`` naming the argument, the expected shape
and the shape that came (``SingularJacobianError`` for an unusable seed).
:func:`as_matrix` is :func:`uvservo.math.checks.as_matrix`, the check the
geometry functions use too.
"""

from __future__ import annotations

import math

import numpy as np

from uvservo.errors import SingularJacobianError
from uvservo.math.checks import as_matrix

__all__ = [
    "as_vector",
    "as_matrix",
    "as_sample_rows",
    "as_fit_inputs",
    "as_update_inputs",
    "check_sizes",
    "check_seed_jacobian",
]


def as_vector(x, size: int, name: str, where: str = "", *, finite: bool = True) -> np.ndarray:
    """``x`` as a float ``(size,)`` array, or ValueError naming expected vs got."""
    arr = np.asarray(x, dtype=float)
    if arr.shape != (size,):
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}{name} must have shape ({size},), got {arr.shape}")
    # x . x is finite exactly when x is, unless it overflows (then the elementwise test decides): a
    # third of the cost of np.isfinite(x).all() at these sizes, and this runs on every estimator call
    if finite and not math.isfinite(arr.dot(arr)) and not np.isfinite(arr).all():
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}{name} must be finite, got {arr}")
    return arr


def as_sample_rows(dq, ds, where: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Check paired sample differences ``dq (K, n)`` and ``ds (K, M)``."""
    dq = np.asarray(dq, dtype=float)
    ds = np.asarray(ds, dtype=float)
    prefix = f"{where}: " if where else ""
    if dq.ndim != 2:
        raise ValueError(f"{prefix}dq must have shape (K, n), got {dq.shape}")
    if ds.ndim != 2 or ds.shape[0] != dq.shape[0]:
        raise ValueError(f"{prefix}ds must have shape ({dq.shape[0]}, M) to pair with dq {dq.shape}, got {ds.shape}")
    if not (np.isfinite(dq).all() and np.isfinite(ds).all()):
        raise ValueError(f"{prefix}dq and ds must be finite")
    return dq, ds


def as_fit_inputs(dq, ds, J_prior, regularization, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """``(dq (K, n), ds (K, M), J0 (M, n), mu)`` of a regularised fit: checked samples, the prior (zeros when
    None) and its weight ``mu >= 0``, finite."""
    dq, ds = as_sample_rows(dq, ds, where)
    shape = (ds.shape[1], dq.shape[1])
    J0 = np.zeros(shape) if J_prior is None else as_matrix(J_prior, shape, "J_prior", where)
    if not (regularization >= 0 and np.isfinite(regularization)):
        raise ValueError(f"{where}: regularization must be finite and >= 0, got {regularization}")
    return dq, ds, J0, float(regularization)


def as_update_inputs(J, P, dq, ds, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(J (M, n), P (n, n), dq (n,), ds (M,))`` of a recursive update step, checked."""
    J = np.asarray(J, dtype=float)
    if J.ndim != 2:
        raise ValueError(f"{where}: J must have shape (M, n), got {J.shape}")
    M, n = J.shape
    return J, as_matrix(P, (n, n), "P", where), as_vector(dq, n, "dq", where), as_vector(ds, M, "ds", where)


def check_sizes(where: str, n_joints, n_features) -> tuple[int, int]:
    """``(n, M)`` as ints, or ValueError unless both are integers >= 1."""
    for label, value in (("n_joints", n_joints), ("n_features", n_features)):
        ok = not isinstance(value, bool) and isinstance(value, (int, np.integer)) and value >= 1
        if not ok:
            raise ValueError(f"{where}: {label} must be an integer >= 1, got {value!r}")
    return int(n_joints), int(n_features)


def check_seed_jacobian(J, shape: tuple[int, int], where: str) -> np.ndarray:
    """A seed Jacobian of ``shape``: ValueError on a bad shape, SingularJacobianError if unusable."""
    J = as_matrix(J, shape, "J", where, finite=False)
    if not np.all(np.isfinite(J)) or not np.any(J):
        raise SingularJacobianError(f"{where}: the exploratory Jacobian must be finite and nonzero")
    return J
