"""What the loop accepts from a component at every step, and what it says when a component breaks that.

A projective feature returns a finite ``s (M,)`` of the taught shape or
raises (:class:`~uvservo.errors.LostFeaturesError`,
:class:`~uvservo.errors.DegenerateGeometryError`); a control law returns a
finite ``qdot (n,)``. Anything else is the component's fault, not the
scene's: the run ends as ``component_error`` and the message names the
component, what it returned and what was expected. The tests are cheap on
the usual path (one dot product); the messages are built only on a fault.
"""

from __future__ import annotations

import math

import numpy as np

from uvservo.errors import ComponentFault

__all__ = ["is_finite_vector", "feature_fault", "command_fault"]


def is_finite_vector(x, size: int) -> bool:
    """Whether ``x`` is a finite ``(size,)`` float array (``x . x`` finite; the elementwise test if it overflows)."""
    if not isinstance(x, np.ndarray) or x.shape != (size,):
        return False
    return math.isfinite(float(x @ x)) or bool(np.isfinite(x).all())


def _what(x) -> str:
    """What a component returned, for a message: its type, shape and where it is not finite."""
    if not isinstance(x, np.ndarray):
        return f"a {type(x).__name__} ({x!r:.80})"
    if x.dtype.kind not in "fiub":
        return f"an array of dtype {x.dtype}, shape {x.shape}"
    text = f"an array of shape {x.shape}"
    x = x.astype(float, copy=False)
    bad = []
    for label, mask in (("NaN", np.isnan(x)), ("inf", np.isinf(x))):
        if mask.any():
            where = np.flatnonzero(mask.reshape(-1)).tolist()
            shown = ", ".join(map(str, where[:8])) + (", ..." if len(where) > 8 else "")
            bad.append(f"{label} at {len(where)} of its {x.size} elements ([{shown}])")
    return text + (" with " + " and ".join(bad) if bad else "")


def feature_fault(s, shape: tuple[int, ...], feature: str, method: str = "compute") -> ComponentFault:
    """The fault of ``feature`` (as :func:`~uvservo.servo.safety.describe_component` names it) returning ``s``."""
    expected = (
        f"expected a finite feature vector of shape {shape}, the shape of s_desired (a feature that cannot "
        "compute s raises LostFeaturesError or DegenerateGeometryError)"
    )
    return ComponentFault(f"{feature} returned from {method}() {_what(s)}; {expected}")


def command_fault(qdot, n: int, control: str, method: str, J=None, J_desired=None, estimator: str = "") -> ComponentFault:
    """The fault of ``control`` returning the command ``qdot`` from ``method`` (``velocity`` or ``constrain``)."""
    message = (
        f"{control} returned from {method}() {_what(qdot)}; expected a finite joint velocity of shape ({n},), "
        "rad/s (the command was not sent)"
    )
    inputs = [(name, value) for name, value in (("J", J), ("J_desired", J_desired)) if value is not None]
    bad = [name for name, value in inputs if not np.isfinite(np.asarray(value, dtype=float)).all()]
    if bad:
        message += f"; its input {' and '.join(bad)} from {estimator or 'the estimator'} was not finite"
    return ComponentFault(message)
