"""Kernel-weighted, exponentially forgetting least-squares Jacobian fit: pure functions.

Each remembered sample ``k`` gives a secant, ``dq_k = q_c - q_k`` and
``ds_k = s_c - s_k`` to the query sample ``c``. The fit is

``J(q_c) = argmin_J sum_k w_k ||ds_k - J dq_k - c||^2 + mu ||J - J_prior||_F^2``,
``w_k = exp(-||dq_k||^2 / (2 h^2)) lambda^age_k / ||dq_k||^2``:

a Gaussian kernel of width ``h`` in joint space (near samples count most),
exponential forgetting in time (a sample ``age_k`` updates old weighs
``lambda^age_k``), and ``1 / ||dq_k||^2``, so that each secant's residual
counts relative to its length. Without that factor a plain least-squares
fit weighs a secant by ``||dq_k||^2``: the far samples, whose secants
average the Jacobian over the whole way from them, would outweigh the near
ones. The weighted solve is uvservo's public
:func:`uvservo.estimation.solve_jacobian_lstsq`.
"""

from __future__ import annotations

import numpy as np

from uvservo.estimation import solve_jacobian_lstsq

__all__ = ["secant_weights", "kernel_jacobian_fit"]


def secant_weights(
    dq: np.ndarray,
    age: np.ndarray,
    bandwidth_rad: float,
    forgetting: float,
    min_step_rad: float = 1e-9,
) -> np.ndarray:
    """Secant weights ``exp(-||dq_k||^2 / (2 h^2)) lambda^age_k / ||dq_k||^2``.

    Parameters
    ----------
    dq : (K, n) array, radians
        Joint differences to the query sample.
    age : (K,) array
        Updates since each sample was taken, ``>= 0``.
    bandwidth_rad : float, radians
        Kernel width ``h > 0``.
    forgetting : float
        ``lambda`` in ``(0, 1]``; 1 = no forgetting.
    min_step_rad : float, radians
        Secants no longer than this carry no information: weight 0.

    Returns
    -------
    w : (K,) array, 1/rad^2
        Nonnegative.
    """
    dq = np.asarray(dq, dtype=float)
    age = np.asarray(age, dtype=float)
    if dq.ndim != 2 or age.shape != (dq.shape[0],):
        raise ValueError(f"secant_weights: expected dq (K, n) and age (K,), got {dq.shape} and {age.shape}")
    if not bandwidth_rad > 0:
        raise ValueError(f"secant_weights: bandwidth_rad must be > 0, got {bandwidth_rad}")
    if not 0 < forgetting <= 1:
        raise ValueError(f"secant_weights: forgetting must be in (0, 1], got {forgetting}")
    if np.any(age < 0):
        raise ValueError("secant_weights: ages must be >= 0")
    d2 = np.einsum("kn,kn->k", dq, dq)
    informative = d2 > max(min_step_rad, 0.0) ** 2
    w = np.zeros(len(d2))
    # in log space: lambda^age underflows long before the product does
    d2_in = d2[informative]
    w[informative] = np.exp(-0.5 * d2_in / bandwidth_rad**2 + age[informative] * np.log(forgetting)) / d2_in
    return w


def kernel_jacobian_fit(
    dq: np.ndarray,
    ds: np.ndarray,
    age: np.ndarray,
    J_prior: np.ndarray,
    *,
    bandwidth_rad: float,
    forgetting: float,
    prior_weight: float,
    min_relative_weight: float = 1e-6,
    min_step_rad: float = 1e-9,
) -> np.ndarray | None:
    """The kernel-weighted, forgetting fit of ``J``, or None without an informative secant.

    Parameters
    ----------
    dq : (K, n) array, radians
        Joint differences to the query sample, ``q_c - q_k``.
    ds : (K, M) array
        Feature differences, ``s_c - s_k``.
    age : (K,) array
        Updates since each sample was taken.
    J_prior : (M, n) array
        The estimate kept on directions the secants do not excite.
    bandwidth_rad, forgetting, min_step_rad
        As in :func:`secant_weights`.
    prior_weight : float
        Tikhonov weight ``mu >= 0`` toward ``J_prior``. The secant terms are
        squared errors of directional derivatives, each weighing at most 1
        (a near, new sample), so ``mu`` is the weight of the prior in
        secants.
    min_relative_weight : float
        Secants weighing less than this fraction of the heaviest are left
        out (they would not move the fit).

    Returns
    -------
    J : (M, n) array or None
        None when every secant is shorter than ``min_step_rad``.
    """
    dq = np.asarray(dq, dtype=float)
    ds = np.asarray(ds, dtype=float)
    w = secant_weights(dq, age, bandwidth_rad, forgetting, min_step_rad)
    if not np.any(w > 0):
        return None
    keep = w >= min_relative_weight * w.max()
    J, _ = solve_jacobian_lstsq(dq[keep], ds[keep], weights=w[keep], J_prior=J_prior, regularization=prior_weight)
    return J
