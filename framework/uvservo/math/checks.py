"""Input checks shared by the pure-math packages.

One implementation per check, so a bad array gets the same message whichever
package it was passed to; each package chooses the exception class (for
example :class:`~uvservo.errors.DegenerateGeometryError` in
:mod:`uvservo.geometry`, ``ValueError`` in :mod:`uvservo.estimation`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["as_matrix"]


def as_matrix(
    x,
    shape: tuple[int, ...],
    name: str,
    where: str = "",
    *,
    finite: bool = True,
    nonzero: bool = False,
    error: type[Exception] = ValueError,
) -> np.ndarray:
    """``x`` as a float array of ``shape``, or ``error`` saying what was expected and what came.

    Parameters
    ----------
    x : array_like
    shape : tuple of int
        The exact shape expected.
    name : str
        The argument's name, as the caller's signature spells it.
    where : str, optional
        The checking function or method, prefixed to the message.
    finite : bool
        Also reject NaN and inf entries.
    nonzero : bool
        Also reject an all-zero array (a projective quantity without meaning).
    error : exception class
        Raised for every failed check; a ``ValueError`` subclass keeps
        ``except ValueError`` working for every caller.

    Returns
    -------
    ndarray
        ``x`` itself when it is a float array already (no copy).

    Examples
    --------
    >>> as_matrix([[1.0, 0.0]], (2, 2), "P", "rls_update")
    Traceback (most recent call last):
    ...
    ValueError: rls_update: P must have shape (2, 2), got (1, 2)
    """
    arr = np.asarray(x, dtype=float)
    shape = tuple(shape)
    prefix = f"{where}: " if where else ""
    if arr.shape != shape:
        raise error(f"{prefix}{name} must have shape {shape}, got {arr.shape}")
    if finite and not np.isfinite(arr).all():
        raise error(f"{prefix}{name} must be finite; it contains NaN or inf entries")
    if nonzero and not arr.any():
        raise error(f"{prefix}{name} is all zeros; a non-zero {shape} array was expected")
    return arr
