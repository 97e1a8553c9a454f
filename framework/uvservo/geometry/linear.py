"""Trifocal tensor from seven or more correspondences: the normalized linear
algorithm (H&Z Alg. 16.1) and algebraic minimization over the epipoles
(H&Z Alg. 16.2), whose result is geometrically valid.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from uvservo.errors import DegenerateGeometryError

from ._checks import as_point_views, check_no_duplicates, check_not_collinear
from ._linalg import homogeneous, skew
from .normalization import normalize_tensor
from .trifocal import _epipoles, transform_tensor

__all__ = ["trifocal_linear", "trifocal_algebraic"]

_NAMES = ("x1", "x2", "x3")
#: Smallest admissible ratio s26/s1 of the linear system (else a null space > 1).
RANK_TOL = 1e-9


def checked_views(x1, x2, x3, min_points: int) -> np.ndarray:
    """Validated ``(3, N, 2)`` correspondences (shapes, finite, distinct, not collinear)."""
    pts = as_point_views((x1, x2, x3), _NAMES, min_points)
    check_no_duplicates(pts, _NAMES)
    check_not_collinear(pts, _NAMES)
    return pts


def normalize_views(pts: np.ndarray):
    """Hartley-normalized homogeneous points ``(3, N, 3)`` and transforms ``(3, 3, 3)``."""
    c = pts.mean(axis=1, keepdims=True)
    d = np.sqrt(((pts - c) ** 2).sum(axis=2)).mean(axis=1)
    s = np.sqrt(2.0) / d
    H = np.zeros((3, 3, 3))
    H[:, 0, 0] = H[:, 1, 1] = s
    H[:, :2, 2] = -s[:, None] * c[:, 0]
    H[:, 2, 2] = 1.0
    return homogeneous((pts - c) * s[:, None, None]), H


def design_matrix(h: np.ndarray) -> np.ndarray:
    """Incidence equations ``(4 N, 27)``: rows s, columns t in {1, 2} of ``[x2]_x T(x1) [x3]_x``."""
    S2 = skew(h[1])[:, :2, :]
    S3 = skew(h[2])[:, :, :2]
    n = h.shape[1]
    return np.einsum("ni,nsj,nkt->nstijk", h[0], S2, S3).reshape(4 * n, 27)


def _pix(Tn: np.ndarray, H: np.ndarray) -> np.ndarray:
    # pixels x = H^{-1} x_n, i.e. M_v = H_v^{-1}
    return transform_tensor(Tn, np.linalg.inv(H[0]), np.linalg.inv(H[1]), np.linalg.inv(H[2]))


def _linear_normalized(A: np.ndarray) -> np.ndarray:
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    if s.size < 27 or not s[-2] > RANK_TOL * s[0]:
        ratio = s[-2] / s[0] if s.size >= 27 else 0.0
        raise DegenerateGeometryError(
            "the correspondences do not determine the tensor: the linear system has a "
            f"null space of dimension > 1 (s26/s1 = {ratio:.2e}). Typical causes: fewer "
            "than 7 points in general position, or views 2 and 3 identical with fewer "
            "than 8 points."
        )
    return Vt[-1].reshape(3, 3, 3)


def trifocal_linear(x1, x2, x3) -> np.ndarray:
    """Normalized linear algorithm (H&Z Alg. 16.1).

    Parameters
    ----------
    x1, x2, x3 : (N, 2) array_like
        Corresponding pixel coordinates, N >= 7.

    Returns
    -------
    (3, 3, 3) ndarray
        Unit-norm tensor in pixel coordinates. Not constrained to be
        geometrically valid (with noise it is not; see
        :func:`trifocal_algebraic`).

    Raises
    ------
    DegenerateGeometryError
        Fewer than 7 points, mismatched shapes, NaN/inf, duplicate or collinear
        points, or a rank-deficient system.
    """
    pts = checked_views(x1, x2, x3, 7)
    h, H = normalize_views(pts)
    return normalize_tensor(_pix(_linear_normalized(design_matrix(h)), H))


# index tables of the map (A, B) -> T_i = a_i e3^T - e2 b_i^T for fixed epipoles
_I, _J, _K = np.meshgrid(np.arange(3), np.arange(3), np.arange(3), indexing="ij")
_ROW = (9 * _I + 3 * _J + _K).ravel()
_COL_A = (3 * _J + _I).ravel()
_COL_B = (9 + 3 * _K + _I).ravel()
_JJ, _KK = _J.ravel(), _K.ravel()


def _epipole_map(e2: np.ndarray, e3: np.ndarray) -> np.ndarray:
    E = np.zeros((27, 18))
    E[_ROW, _COL_A] = e3[_KK]
    E[_ROW, _COL_B] = -e2[_JJ]
    return E


def _tensor_given_epipoles(R: np.ndarray, e2: np.ndarray, e3: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Unit ``t = E a`` minimizing ``|R t|`` (H&Z Alg. 16.2 inner step)."""
    U, s, _ = np.linalg.svd(_epipole_map(e2, e3), full_matrices=False)
    Up = U[:, s > 1e-10 * s[0]]
    _, _, Vt = np.linalg.svd(R @ Up, full_matrices=False)
    t = Up @ Vt[-1]
    return t if t @ ref >= 0 else -t


def trifocal_algebraic(x1, x2, x3, max_iterations: int = 100) -> np.ndarray:
    """Algebraic minimization over the epipoles (H&Z Alg. 16.2).

    Starts from the normalized linear solution; Levenberg-Marquardt over the
    6 epipole coordinates minimizes the algebraic error ``|A t|`` subject to
    ``t = E(e', e'') a``, ``|t| = 1``, so the result is geometrically valid.

    Parameters
    ----------
    x1, x2, x3 : (N, 2) array_like
        Corresponding pixel coordinates, N >= 7.
    max_iterations : int
        Bound on residual evaluations / 7 of the LM loop.

    Returns
    -------
    (3, 3, 3) ndarray
        Unit-norm, geometrically valid tensor in pixel coordinates.
    """
    pts = checked_views(x1, x2, x3, 7)
    h, H = normalize_views(pts)
    A = design_matrix(h)
    T0 = _linear_normalized(A)
    R = np.linalg.qr(A, mode="r") if A.shape[0] >= 27 else A
    e2, e3 = _epipoles(T0)
    t0 = T0.reshape(27)

    def residual(p):
        return R @ _tensor_given_epipoles(R, p[:3], p[3:], t0)

    sol = least_squares(residual, np.concatenate([e2, e3]), method="lm",
                        max_nfev=7 * max_iterations, xtol=1e-12, ftol=1e-12)
    p = sol.x
    t = _tensor_given_epipoles(R, p[:3], p[3:], t0)
    return normalize_tensor(_pix(t.reshape(3, 3, 3), H))
