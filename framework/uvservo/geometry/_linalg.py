"""Small fixed-size linear algebra used by the geometry modules.

Determinants of 4x4 matrices made of camera rows are computed through Pluecker
coordinates of row pairs: one ``einsum`` gives all 27 tensor entries (H&Z eq.
17.12) or all 9 fundamental-matrix entries (H&Z eq. 17.3), for any leading
batch shape.

The ``*_raw`` kernels are public (re-exported by :mod:`uvservo.geometry`):
they are the unchecked fast path under the checked, normalizing functions
(:func:`~uvservo.geometry.trifocal_from_cameras`,
:func:`~uvservo.geometry.fundamental_from_cameras`,
:func:`~uvservo.geometry.camera_centre`), for callers that evaluate them at
every servo step on cameras they have checked once. The other helpers are
private.
"""

from __future__ import annotations

import numpy as np

__all__ = ["trifocal_raw", "fundamental_raw", "camera_centre_raw"]

# Pluecker index pairs (a, b) of a 4-vector wedge, and the sign of the
# complementary pair in the Laplace expansion of a 4x4 determinant.
_IA = np.array([0, 0, 0, 1, 1, 2])
_IB = np.array([1, 2, 3, 2, 3, 3])
_DUAL_SIGN = np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0])
# Cyclic row pairs of a camera: row i removed, order (i+1, i+2) carries (-1)^i.
_R1 = np.array([1, 2, 0])
_R2 = np.array([2, 0, 1])


def wedge(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Pluecker coordinates ``(..., 6)`` of the pair of 4-vectors ``u, v``."""
    return u[..., _IA] * v[..., _IB] - u[..., _IB] * v[..., _IA]


def dual(L: np.ndarray) -> np.ndarray:
    """Dual Pluecker vector: ``det[u; v; p; q] = dual(wedge(u, v)) @ wedge(p, q)``."""
    return L[..., ::-1] * _DUAL_SIGN


def camera_lines(P: np.ndarray) -> np.ndarray:
    """Pluecker vectors ``(..., 3, 6)`` of the cyclic row pairs of cameras ``(..., 3, 4)``."""
    return wedge(P[..., _R1, :], P[..., _R2, :])


def trifocal_raw(P1: np.ndarray, P2: np.ndarray, P3: np.ndarray) -> np.ndarray:
    """Unscaled trifocal tensor of three cameras: the unchecked fast path.

    ``T[..., i, j, k]`` is the signed 4x4 determinant of H&Z eq. 17.12; for
    ``P1 = [I | 0]`` this is exactly ``T_i = a_i b4^T - a4 b_i^T``. The tensor
    is linear in each camera, so a batch of basis cameras gives its matrix.

    Parameters
    ----------
    P1, P2, P3 : (..., 3, 4) ndarray
        Float cameras whose leading shapes broadcast together. Nothing is
        checked: not the shapes (a wrong one gives a wrong result or a numpy
        error), finiteness, rank nor distinct centres.

    Returns
    -------
    (..., 3, 3, 3) ndarray
        Not normalized: its scale and sign follow the cameras' (see
        :func:`~uvservo.geometry.trifocal_from_cameras` for the checked,
        unit-norm tensor).
    """
    L1 = dual(camera_lines(P1))
    W = wedge(P2[..., :, None, :], P3[..., None, :, :])
    return np.einsum("...ik,...qrk->...iqr", L1, W)


def fundamental_raw(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """Unscaled fundamental matrix of two cameras: the unchecked fast path.

    ``F[..., j, i]`` is the signed 4x4 determinant of H&Z eq. 17.3, so that
    ``x2^T F x1 = 0`` for corresponding pixels.

    Parameters
    ----------
    P1, P2 : (..., 3, 4) ndarray
        Float cameras whose leading shapes broadcast together; nothing is
        checked (see :func:`trifocal_raw`).

    Returns
    -------
    (..., 3, 3) ndarray
        Not normalized (see :func:`~uvservo.geometry.fundamental_from_cameras`
        for the checked, unit-norm matrix). All zeros when the centres coincide.
    """
    L1 = dual(camera_lines(P1))
    L2 = camera_lines(P2)
    return np.einsum("...ik,...jk->...ji", L1, L2)


def camera_centre_raw(P: np.ndarray) -> np.ndarray:
    """Homogeneous centre of cameras by signed 3x3 minors: the unchecked fast path.

    ``C_k = (-1)^k det(P without column k)``, so ``P @ C = 0`` and ``C``
    scales as the cube of ``P``.

    Parameters
    ----------
    P : (..., 3, 4) ndarray
        Float cameras; nothing is checked (shape, finiteness, rank).

    Returns
    -------
    (..., 4) ndarray
        Not normalized (see :func:`~uvservo.geometry.camera_centre` for the
        checked, unit-norm centre). All zeros when ``P`` has rank < 3.
    """
    cols = np.array([[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]])
    d = np.linalg.det(np.moveaxis(P[..., :, cols], -2, -3))
    return d * np.array([1.0, -1.0, 1.0, -1.0])


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices ``(..., 3, 3)`` of vectors ``(..., 3)``: ``skew(a) @ b = a x b``."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        [np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2
    )


def homogeneous(x: np.ndarray) -> np.ndarray:
    """Append a coordinate 1: ``(..., 2) -> (..., 3)``."""
    return np.concatenate([x, np.ones(x.shape[:-1] + (1,))], axis=-1)
