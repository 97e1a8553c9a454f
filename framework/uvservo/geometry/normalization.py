"""Scale and sign normalization of projective entities, vectorization of the
trifocal tensor, and Hartley normalization of image points.

Projective entities (trifocal tensors, fundamental matrices, homographies) are
defined up to a non-zero scale. Every one of them leaves this package with unit
Frobenius norm and a definite sign, so that they can be compared and used as
feature vectors.
"""

from __future__ import annotations

import numpy as np

from uvservo.errors import DegenerateGeometryError
from uvservo.math import checks

from ._checks import as_numeric

__all__ = [
    "normalize_tensor",
    "normalize_fundamental",
    "normalize_homography",
    "tensor_to_vector",
    "vector_to_tensor",
    "hartley_normalization",
]


def _normalize(M, reference, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = as_numeric(M, what, f"an array of shape {shape}")
    a = checks.as_matrix(a, shape, what, finite=False, error=DegenerateGeometryError)
    flat = a.reshape(-1)
    # the norm finds NaN and inf as well, and costs one product
    norm = float(np.sqrt(flat @ flat))
    if not np.isfinite(norm):
        raise DegenerateGeometryError(f"{what} must be finite; it contains NaN or inf entries")
    if norm == 0.0:
        raise DegenerateGeometryError(f"{what} is all zeros; it has no projective meaning")
    if reference is None:
        sign = 1.0 if flat[np.argmax(np.abs(flat))] >= 0 else -1.0
    else:
        r = np.asarray(reference, dtype=float)
        if r.shape != shape:
            raise DegenerateGeometryError(
                f"reference must have the shape of the {what}, {shape}; got shape {r.shape}."
            )
        sign = 1.0 if float(flat @ r.reshape(-1)) >= 0 else -1.0
    return a * (sign / norm)


def normalize_tensor(T, reference=None) -> np.ndarray:
    """Scale a trifocal tensor to unit Frobenius norm with a definite sign.

    Parameters
    ----------
    T : (3, 3, 3) array_like
        Trifocal tensor, ``T[i, j, k] = T_i^{jk}``.
    reference : (3, 3, 3) array_like, optional
        If given, the sign is chosen so that ``<T, reference> >= 0``; normalizing
        each tensor of a sequence against the previous one gives a continuous
        sequence. Otherwise the largest-magnitude element is made positive.

    Returns
    -------
    (3, 3, 3) ndarray
        The normalized tensor.
    """
    return _normalize(T, reference, (3, 3, 3), "trifocal tensor")


def normalize_fundamental(F, reference=None) -> np.ndarray:
    """The fundamental matrix ``F (3, 3)`` at unit Frobenius norm, its sign fixed as by :func:`normalize_tensor` (``reference (3, 3)``)."""
    return _normalize(F, reference, (3, 3), "fundamental matrix")


def normalize_homography(H, reference=None) -> np.ndarray:
    """The homography ``H (3, 3)`` at unit Frobenius norm, its sign fixed as by :func:`normalize_tensor` (``reference (3, 3)``)."""
    return _normalize(H, reference, (3, 3), "homography")


def tensor_to_vector(T) -> np.ndarray:
    """Vectorize a trifocal tensor in C order (i, then j, then k).

    Parameters
    ----------
    T : (3, 3, 3) array_like

    Returns
    -------
    (27,) ndarray
        ``t[9 * i + 3 * j + k] = T[i, j, k]``.
    """
    a = as_numeric(T, "trifocal tensor", "an array of shape (3, 3, 3)")
    a = checks.as_matrix(a, (3, 3, 3), "trifocal tensor", finite=False, error=DegenerateGeometryError)
    return a.reshape(27).copy()


def vector_to_tensor(t) -> np.ndarray:
    """Inverse of :func:`tensor_to_vector`.

    Parameters
    ----------
    t : (27,) array_like

    Returns
    -------
    (3, 3, 3) ndarray
    """
    a = as_numeric(t, "tensor vector", "an array of shape (27,)")
    a = checks.as_matrix(a, (27,), "tensor vector", finite=False, error=DegenerateGeometryError)
    return a.reshape(3, 3, 3).copy()


def hartley_normalization(points) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic normalization of image points (Hartley 1997).

    Parameters
    ----------
    points : (N, 2) array_like
        Pixel coordinates.

    Returns
    -------
    normalized : (N, 2) ndarray
        Points with centroid at the origin and mean distance sqrt(2) from it.
    H : (3, 3) ndarray
        Similarity with ``[normalized, 1]^T ~ H [points, 1]^T``.
    """
    x = np.asarray(points, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2 or x.shape[0] < 1:
        raise DegenerateGeometryError(f"points must be an (N, 2) array with N >= 1; got shape {x.shape}.")
    c = x.mean(axis=0)
    d = np.sqrt(((x - c) ** 2).sum(axis=1)).mean()
    if not np.isfinite(d) or d <= 0:
        raise DegenerateGeometryError("cannot normalize points that are all identical or not finite.")
    s = np.sqrt(2.0) / d
    H = np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])
    return (x - c) * s, H
