"""Checks of Jacobian estimators (learning and analytic ones) and of control laws."""

from __future__ import annotations

import numpy as np

from uvservo.errors import JointLimitError

from ._subject import build as _build
from ._subject import fail as _fail

__all__ = [
    "check_estimator_recovers_linear_map",
    "check_estimator_reset",
    "check_estimator_rejects_bad_shapes",
    "check_analytic_estimator",
    "check_control_zero_error",
    "check_control_converges_on_linear_plant",
    "check_control_rejects_bad_shapes",
    "check_control_constrain",
]


def _linear_plant(M: int, n: int, seed: int):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(M, n))
    b = rng.normal(size=M)
    return A, b, rng


def check_estimator_recovers_linear_map(kind: str, cls) -> None:
    """From samples of ``s = A q + b`` spanning joint space, J tends to A."""
    n, M = 6, 12
    A, b, rng = _linear_plant(M, n, 1)
    est = _build(cls)
    est.reset(n, M)
    q = rng.uniform(-0.2, 0.2, n)
    s = A @ q + b
    est.update(q, s)
    if est.needs_exploration(q):
        est.initialize(q, s, A + 0.3 * rng.normal(size=A.shape))
    for _ in range(300):
        q = q + rng.normal(scale=0.01, size=n)
        s = A @ q + b
        est.update(q, s)
        if est.needs_exploration(q):
            est.initialize(q, s, A + 0.3 * rng.normal(size=A.shape))
    J = np.asarray(est.jacobian(q))
    if J.shape != (M, n):
        _fail(cls, f"jacobian() must have shape ({M}, {n}), got {J.shape}")
    err = np.linalg.norm(J - A) / np.linalg.norm(A)
    if not err < 1e-2:
        _fail(cls, f"after 300 samples of a linear map the relative Jacobian error is {err:.3g} (expected < 1e-2)")


def check_estimator_reset(kind: str, cls) -> None:
    """reset() forgets: a second, different map is learnt from scratch."""
    n, M = 6, 8
    est = _build(cls)
    for seed in (2, 3):
        A, b, rng = _linear_plant(M, n, seed)
        est.reset(n, M)
        q = np.zeros(n)
        est.update(q, A @ q + b)
        if est.needs_exploration(q):
            est.initialize(q, A @ q + b, A.copy())
        for _ in range(100):
            q = q + rng.normal(scale=0.01, size=n)
            est.update(q, A @ q + b)
            if est.needs_exploration(q):
                est.initialize(q, A @ q + b, A.copy())
        err = np.linalg.norm(est.jacobian(q) - A) / np.linalg.norm(A)
        if not err < 1e-2:
            _fail(cls, f"after reset() the estimate of a new map has relative error {err:.3g}")


def check_estimator_rejects_bad_shapes(kind: str, cls) -> None:
    """Mis-shaped samples are a ValueError (6 joints, or the estimator's ``n_joints`` when it gives one)."""
    est = _build(cls)
    n = int(getattr(est, "n_joints", 6))
    est.reset(n, 12)
    for q, s in ((np.zeros(n - 1), np.zeros(12)), (np.zeros(n), np.zeros(11))):
        try:
            est.update(q, s)
        except ValueError:
            continue
        _fail(cls, f"accepted a sample with q {q.shape} and s {s.shape} after reset({n}, 12)")


def check_analytic_estimator(kind: str, cls) -> None:
    """An analytic estimator (``analytic = True``) never asks for exploration, gives a finite ``J (M, n)``
    from its samples, and forgets them on reset(): the same samples give the same J in a new instance.

    It replaces the learning checks, since it computes J from its model
    rather than learning a map; it is fed 6 features and 6 joints, or the
    estimator's ``n_joints`` when it gives one (a model of one arm).
    """
    first = _build(cls)
    n, M = int(getattr(first, "n_joints", 6)), 6
    rng = np.random.default_rng(8)
    samples = [(rng.uniform(-0.5, 0.5, n), rng.normal(scale=0.1, size=M)) for _ in range(5)]

    def run(est) -> np.ndarray:
        est.reset(n, M)
        for q, s in samples:
            est.update(q, s)
            if est.needs_exploration(q):
                _fail(cls, f"is analytic but asked for exploratory motions at q = {q}")
        return np.asarray(est.jacobian(q), dtype=float)

    J = run(first)
    if J.shape != (M, n) or not np.all(np.isfinite(J)):
        _fail(cls, f"jacobian() must be a finite ({M}, {n}) array, got {J!r}")
    first.reset(n, M)
    first.update(*samples[0])  # a different history before the next reset
    again, fresh = run(first), run(_build(cls))
    if not (np.allclose(again, J) and np.allclose(fresh, J)):
        _fail(cls, "the same samples after reset() (or in a new instance) give a different Jacobian")


# ----------------------------------------------------------------- control laws


def check_control_zero_error(kind: str, cls) -> None:
    """No error, no motion."""
    law = _build(cls)
    law.reset()
    A, b, _ = _linear_plant(12, 6, 4)
    qdot = np.asarray(law.velocity(b, b.copy(), A, A))
    if qdot.shape != (6,) or not np.allclose(qdot, 0.0, atol=1e-12):
        _fail(cls, f"zero error gave velocity {qdot}")


def check_control_converges_on_linear_plant(kind: str, cls) -> None:
    """With the exact Jacobian of a linear plant the error falls to 1e-3 of its start."""
    law = _build(cls)
    law.reset()
    A, b, rng = _linear_plant(12, 6, 5)
    q_goal = rng.uniform(-0.3, 0.3, 6)
    s_d = A @ q_goal + b
    q = np.zeros(6)
    e0 = np.linalg.norm(A @ q + b - s_d)
    for _ in range(500):
        s = A @ q + b
        qdot = np.asarray(law.velocity(s, s_d, A, A))
        if qdot.shape != (6,) or not np.all(np.isfinite(qdot)):
            _fail(cls, f"returned {qdot!r}, expected a finite (6,) vector")
        q = q + 0.1 * qdot
    e = np.linalg.norm(A @ q + b - s_d)
    if not e < 1e-3 * e0:
        _fail(cls, f"on a linear plant with the exact Jacobian the error went from {e0:.3g} to {e:.3g}")


def check_control_rejects_bad_shapes(kind: str, cls) -> None:
    """Mismatched s, s_desired and J are a ValueError."""
    law = _build(cls)
    A, b, _ = _linear_plant(12, 6, 6)
    try:
        law.velocity(b, b[:-1], A, A)
    except ValueError:
        return
    _fail(cls, "accepted s and s_desired of different shapes")


def check_control_constrain(kind: str, cls) -> None:
    """``constrain(q, qdot, joint_limits, dt)`` returns a finite ``(n,)`` velocity inside the limits; at a limit,
    driving further out, it returns one or refuses with JointLimitError."""
    law = _build(cls)
    law.reset()
    n, dt = 6, 0.1
    limits = np.tile([-1.0, 1.0], (n, 1))
    qdot = 0.2 * np.linspace(-1.0, 1.0, n) + 0.05
    for q, where in ((np.zeros(n), "inside the limits"), (np.full(n, 0.999), "at the upper limits")):
        try:
            out = np.asarray(law.constrain(q.copy(), qdot.copy(), limits.copy(), dt), dtype=float)
        except JointLimitError:
            if where == "inside the limits":
                _fail(cls, f"constrain() raised JointLimitError {where}, at q = {q}")
            continue
        if out.shape != (n,):
            _fail(cls, f"constrain() {where} returned shape {out.shape}, expected ({n},) like qdot")
        if not np.all(np.isfinite(out)):
            _fail(cls, f"constrain() {where} returned a non-finite velocity {out}")
