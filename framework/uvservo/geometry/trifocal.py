"""The trifocal tensor: from cameras, back to cameras and epipoles, validity,
point-point-point incidence, and the tensor of a repeated view.

Convention: ``T[i, j, k] = T_i^{jk}``; for ``P1 = [I | 0]``, ``P2 = [A | a4]``,
``P3 = [B | b4]``, ``T_i = a_i b4^T - a4 b_i^T`` (H&Z eq. 15.1). Incidence of a
correspondence ``x1 <-> x2 <-> x3``: ``[x2]_x (sum_i x1^i T_i) [x3]_x = 0``.
Every tensor returned here has unit Frobenius norm and the sign rule of
:func:`~uvservo.geometry.normalization.normalize_tensor`.
"""

from __future__ import annotations

import numpy as np

from uvservo.errors import DegenerateGeometryError

from ._checks import as_camera, as_matrix, as_point_views
from ._linalg import camera_centre_raw, homogeneous, skew, trifocal_raw
from .normalization import normalize_fundamental, normalize_tensor

__all__ = [
    "trifocal_from_cameras",
    "trifocal_epipoles",
    "cameras_from_trifocal",
    "fundamentals_from_trifocal",
    "trifocal_from_fundamental",
    "trifocal_validity_error",
    "is_valid_trifocal",
    "trifocal_incidence_residuals",
]

# flat positions of -[f]_x entries equal to +f (1,2 ; 2,0 ; 0,1) and to -f
_SKEW_POS = np.array([5, 6, 1])
_SKEW_NEG = np.array([7, 2, 3])

#: Relative size under which a camera centre counts as lying at another's centre.
COINCIDENT_TOL = 1e-10


def trifocal_from_cameras(P1, P2, P3) -> np.ndarray:
    """Trifocal tensor of three arbitrary (not necessarily canonical) cameras.

    Uses the determinant form ``T_i^{qr} = (-1)^{i+1} det[~a^i; b^q; c^r]``
    (H&Z eq. 17.12), which equals ``T_i = a_i b4^T - a4 b_i^T`` when
    ``P1 = [I | 0]``.

    Parameters
    ----------
    P1, P2, P3 : (3, 4) array_like
        Camera matrices of views 1, 2, 3 (any projective frame).

    Returns
    -------
    (3, 3, 3) ndarray
        Unit-norm tensor ``T[i, j, k] = T_i^{jk}``.

    Raises
    ------
    DegenerateGeometryError
        A camera is not finite or not of rank 3, or the centre of view 1
        coincides with the centre of view 2 or 3 (the tensor then carries no
        epipole). Views 2 and 3 may coincide: that tensor is
        :func:`trifocal_from_fundamental` of ``F21``.
    """
    P1 = as_camera(P1, "P1")
    P2 = as_camera(P2, "P2")
    P3 = as_camera(P3, "P3")
    C1 = camera_centre_raw(P1)
    C1 = C1 / np.linalg.norm(C1)
    for P, name in ((P2, "P2"), (P3, "P3")):
        e = P @ C1
        if np.linalg.norm(e) <= COINCIDENT_TOL * np.linalg.norm(P):
            raise DegenerateGeometryError(
                f"coincident cameras: the centre of P1 is the centre of {name}; "
                "the trifocal tensor needs distinct centres for views (1, 2) and (1, 3)."
            )
    return normalize_tensor(trifocal_raw(P1, P2, P3))


def _epipoles(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit epipoles ``e2, e3`` (images of centre 1 in views 2, 3) of a tensor."""
    U, S, Vt = np.linalg.svd(T)
    if np.any(S[:, 1] <= 1e-10 * S[:, 0]):
        raise DegenerateGeometryError(
            "degenerate trifocal tensor: some T_i has rank < 2, so its epipoles are "
            "undetermined (coincident camera centres?)."
        )
    u = U[:, :, 2]  # left null vectors, rows
    v = Vt[:, 2, :]  # right null vectors, rows
    _, su, vu = np.linalg.svd(u)
    _, sv, vv = np.linalg.svd(v)
    if su[1] <= 1e-10 * su[0] or sv[1] <= 1e-10 * sv[0]:
        raise DegenerateGeometryError(
            "degenerate trifocal tensor: the null vectors of T_1, T_2, T_3 do not "
            "determine the epipoles."
        )
    return vu[2], vv[2]


def _check_tensor(T, name: str = "T") -> np.ndarray:
    return as_matrix(T, name, (3, 3, 3))


def trifocal_epipoles(T) -> tuple[np.ndarray, np.ndarray]:
    """Epipoles ``e2, e3 (3,)`` of view 1's centre in views 2 and 3 of the tensor ``T (3, 3, 3)`` (H&Z Alg. 15.1).

    Unit homogeneous vectors ``e'`` (view 2) and ``e''`` (view 3); the sign is
    arbitrary but deterministic.
    """
    return _epipoles(_check_tensor(T))


def _cameras(T: np.ndarray):
    e2, e3 = _epipoles(T)
    A = np.einsum("ijk,k->ji", T, e3)
    B = (np.outer(e3, e3) - np.eye(3)) @ np.einsum("ijk,j->ki", T, e2)
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    return P1, np.column_stack([A, e2]), np.column_stack([B, e3]), e2, e3


def cameras_from_trifocal(T) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cameras ``P1, P2, P3 (3, 4)`` of the tensor ``T (3, 3, 3)`` in the canonical frame (H&Z Alg. 15.1).

    ``P1 = [I | 0]``, ``P2 = [[T1, T2, T3] e'' | e']``,
    ``P3 = [(e'' e''^T - I)[T1^T, T2^T, T3^T] e' | e'']``; their tensor is
    ``T`` up to scale if ``T`` is geometrically valid.
    """
    P1, P2, P3, _, _ = _cameras(_check_tensor(T))
    return P1, P2, P3


def fundamentals_from_trifocal(T) -> tuple[np.ndarray, np.ndarray]:
    """Fundamental matrices ``F21, F31 (3, 3)`` encoded by the tensor ``T (3, 3, 3)``.

    Unit-norm; ``x2^T F21 x1 = 0`` and ``x3^T F31 x1 = 0``.
    """
    _, P2, P3, e2, e3 = _cameras(_check_tensor(T))
    F21 = skew(e2) @ P2[:, :3]
    F31 = skew(e3) @ P3[:, :3]
    return normalize_fundamental(F21), normalize_fundamental(F31)


def trifocal_from_fundamental(F) -> np.ndarray:
    """Trifocal tensor of the views (1, 2, 2), from the fundamental matrix ``F21``.

    For ``P1 = [I | 0]`` and ``P2 = P3 = [[e']_x F + e' v^T | k e']`` the tensor is
    ``T_i = a_i e'^T - e' a_i^T = -|e'|^2 [f_i]_x`` with ``f_i`` the i-th column of
    ``F``: ``v`` and ``k`` cancel, and so does ``e'``. This is the servo's
    desired feature ``T(initial, desired, desired)``.

    Parameters
    ----------
    F : (3, 3) array_like
        Fundamental matrix with ``x2^T F x1 = 0``; projected to rank 2 if it is
        not of rank 2 already.

    Returns
    -------
    (3, 3, 3) ndarray
        Unit-norm tensor, ``T[i] = -[F[:, i]]_x`` up to scale.
    """
    F = as_matrix(F, "F", (3, 3))
    n = np.sqrt((F * F).sum())
    G = F.T @ F
    if not (n**4 - (G * G).sum()) > 1e-13 * n**4:  # = 2 e2(sigma^2) ~ 2 s1^2 s2^2
        raise DegenerateGeometryError("F must have rank 2; it has rank 1 (or is nearly so).")
    if abs(np.linalg.det(F)) > 1e-13 * n**3:
        U, s, Vt = np.linalg.svd(F)
        if s[1] <= 1e-10 * s[0]:
            raise DegenerateGeometryError(f"F must have rank 2; its singular values are {s}.")
        F = (U[:, :2] * s[:2]) @ Vt[:2]
    # T[i] = -[f_i]_x: T[i, 0, 1] = f2, T[i, 0, 2] = -f1, T[i, 1, 0] = -f2, ...
    T = np.zeros((3, 9))
    T[:, _SKEW_POS] = F.T
    T[:, _SKEW_NEG] = -F.T
    return normalize_tensor(T.reshape(3, 3, 3))


def trifocal_validity_error(T) -> float:
    """Distance of a tensor from the set of geometrically valid tensors.

    The cameras are recomputed from the tensor (:func:`cameras_from_trifocal`)
    and the tensor of those cameras is compared with ``T``, both unit-normalized.

    Parameters
    ----------
    T : (3, 3, 3) array_like

    Returns
    -------
    float
        Frobenius distance between the two unit tensors (0 for a valid tensor).
        ``inf`` if the epipoles of ``T`` are undetermined.
    """
    T = _check_tensor(T)
    try:
        P1, P2, P3, _, _ = _cameras(T)
    except DegenerateGeometryError:
        return float("inf")
    R = trifocal_raw(P1, P2, P3)
    nr = np.linalg.norm(R)
    if nr == 0:
        return float("inf")
    Tn = normalize_tensor(T)
    return float(np.linalg.norm(Tn - normalize_tensor(R, reference=Tn)))


def is_valid_trifocal(T, tol: float = 1e-8) -> bool:
    """Whether ``T`` is a geometrically valid trifocal tensor within ``tol``.

    Parameters
    ----------
    T : (3, 3, 3) array_like
    tol : float
        Bound on :func:`trifocal_validity_error` (unit-norm tensors).

    Returns
    -------
    bool
    """
    return trifocal_validity_error(T) <= tol


def transform_tensor(T: np.ndarray, M1: np.ndarray, M2: np.ndarray, M3: np.ndarray) -> np.ndarray:
    """Tensor in new image coordinates ``x_v' = M_v x_v`` (no checks, no scaling).

    ``T'_{ijk} = (M1^{-1})^r_i (M2)_j^s (M3)_k^t T_{rst}``: points of view 1
    transform contravariantly, the lines of views 2 and 3 covariantly.
    """
    return np.einsum("ri,js,kt,...rst->...ijk", np.linalg.inv(M1), M2, M3, T)


def trifocal_incidence_residuals(T, x1, x2, x3) -> np.ndarray:
    """Point-point-point incidence ``[x2]_x (sum_i x1^i T_i) [x3]_x`` per point.

    Parameters
    ----------
    T : (3, 3, 3) array_like
    x1, x2, x3 : (N, 2) array_like
        Corresponding pixel coordinates in views 1, 2, 3.

    Returns
    -------
    (N, 3, 3) ndarray
        Zero for exact correspondences. Algebraic units; for a relative
        measure divide by ``|T| |x1| |x2| |x3|`` (homogeneous norms).
    """
    T = _check_tensor(T)
    pts = as_point_views((x1, x2, x3), ("x1", "x2", "x3"), 1)
    h = homogeneous(pts)
    return np.einsum("nsj,ijk,nkt,ni->nst", skew(h[1]), T, skew(h[2]), h[0])
