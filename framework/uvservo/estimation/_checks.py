"""Input checks shared by the estimation functions and components.

Every check raises ``ValueError`` naming the argument, the expected shape
and the shape that came.
"""

from __future__ import annotations

import numpy as np

__all__ = ["as_vector", "as_matrix", "as_sample_rows"]


def as_vector(x, size: int, name: str, where: str = "", *, finite: bool = True) -> np.ndarray:
    """``x`` as a float ``(size,)`` array, or ValueError naming expected vs got."""
    arr = np.asarray(x, dtype=float)
    prefix = f"{where}: " if where else ""
    if arr.shape != (size,):
        raise ValueError(f"{prefix}{name} must have shape ({size},), got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{prefix}{name} must be finite, got {arr}")
    return arr


def as_matrix(x, shape: tuple[int, int], name: str, where: str = "", *, finite: bool = True) -> np.ndarray:
    """``x`` as a float array of ``shape``, or ValueError naming expected vs got."""
    arr = np.asarray(x, dtype=float)
    prefix = f"{where}: " if where else ""
    if arr.shape != tuple(shape):
        raise ValueError(f"{prefix}{name} must have shape {tuple(shape)}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{prefix}{name} must be finite")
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
    if not (np.all(np.isfinite(dq)) and np.all(np.isfinite(ds))):
        raise ValueError(f"{prefix}dq and ds must be finite")
    return dq, ds
