"""Checks of Jacobian estimators (learning and analytic ones) and of control laws.

Each check runs with every number of joints of :data:`JOINT_COUNTS`: a
six-joint arm and a redundant seven-joint one (a Panda, an iiwa), so that a
component that assumes six joints fails. An estimator that gives
``n_joints`` (a model of one arm) is checked with that number alone.
"""

from __future__ import annotations

import contextlib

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
    "JOINT_COUNTS",
]

#: the numbers of joints the estimator and control-law checks run with: six, and a redundant arm's seven
JOINT_COUNTS: tuple[int, ...] = (6, 7)


def _joint_counts(component) -> tuple[int, ...]:
    """:data:`JOINT_COUNTS`, or the component's own ``n_joints`` when it gives one."""
    n = getattr(component, "n_joints", None)
    return JOINT_COUNTS if n is None else (int(n),)


@contextlib.contextmanager
def _joints(cls, n: int):
    """An error the component raises in the block, with ``n`` joints, is the check's failure, naming ``n``."""
    try:
        yield
    except AssertionError:
        raise
    except Exception as err:  # noqa: BLE001 - any error is the finding
        arm = " (a redundant arm)" if n > 6 else ""
        _fail(cls, f"with {n} joints{arm} it raised {type(err).__name__}: {err}")


def _linear_plant(M: int, n: int, seed: int):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(M, n))
    b = rng.normal(size=M)
    return A, b, rng


def check_estimator_recovers_linear_map(kind: str, cls) -> None:
    """From samples of ``s = A q + b`` spanning joint space, J tends to A (for 6 and 7 joints)."""
    est = _build(cls)
    for n in _joint_counts(est):
        with _joints(cls, n):
            _recovers_linear_map(est, cls, n, 12)


def _recovers_linear_map(est, cls, n: int, M: int) -> None:
    A, b, rng = _linear_plant(M, n, 1)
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
        _fail(cls, f"with {n} joints jacobian() must have shape ({M}, {n}), got {J.shape}")
    err = np.linalg.norm(J - A) / np.linalg.norm(A)
    if not err < 1e-2:
        _fail(
            cls,
            f"after 300 samples of a linear map of {n} joints the relative Jacobian error is {err:.3g} "
            "(expected < 1e-2)",
        )


def check_estimator_reset(kind: str, cls) -> None:
    """reset() forgets: a second, different map is learnt from scratch, also one of another number of joints."""
    est = _build(cls)
    M = 8
    for n, seed in [(n, seed) for n in _joint_counts(est) for seed in (2, 3)]:
        with _joints(cls, n):
            err = _error_after_reset(est, n, M, seed)
        if not err < 1e-2:
            _fail(cls, f"after reset({n}, {M}) the estimate of a new map has relative error {err:.3g}")


def _error_after_reset(est, n: int, M: int, seed: int) -> float:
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
    return float(np.linalg.norm(est.jacobian(q) - A) / np.linalg.norm(A))


def check_estimator_rejects_bad_shapes(kind: str, cls) -> None:
    """Mis-shaped samples are a ValueError (6 and 7 joints, or the estimator's ``n_joints`` when it gives one)."""
    est = _build(cls)
    for n in _joint_counts(est):
        with _joints(cls, n):
            est.reset(n, 12)
        for q, s in ((np.zeros(n - 1), np.zeros(12)), (np.zeros(n + 1), np.zeros(12)), (np.zeros(n), np.zeros(11))):
            try:
                est.update(q, s)
            except ValueError:
                continue
            _fail(cls, f"accepted a sample with q {q.shape} and s {s.shape} after reset({n}, 12)")


def check_analytic_estimator(kind: str, cls) -> None:
    """An analytic estimator (``analytic = True``) never asks for exploration, gives a finite ``J (M, n)``
    from its samples, and forgets them on reset(): the same samples give the same J in a new instance.

    It replaces the learning checks, since it computes J from its model
    rather than learning a map; it is fed 6 features and 6 or 7 joints, or the
    estimator's ``n_joints`` when it gives one (a model of one arm).
    """
    first = _build(cls)
    for n in _joint_counts(first):
        with _joints(cls, n):
            _analytic_estimator(first, cls, n, 6)


def _analytic_estimator(first, cls, n: int, M: int) -> None:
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
    """No error, no motion (6 and 7 joints)."""
    law = _build(cls)
    for n in JOINT_COUNTS:
        law.reset()
        A, b, _ = _linear_plant(12, n, 4)
        with _joints(cls, n):
            qdot = np.asarray(law.velocity(b, b.copy(), A, A))
        if qdot.shape != (n,) or not np.allclose(qdot, 0.0, atol=1e-12):
            _fail(cls, f"zero error with {n} joints gave velocity {qdot}, expected zeros of shape ({n},)")


def check_control_converges_on_linear_plant(kind: str, cls) -> None:
    """With the exact Jacobian of a linear plant the error falls to 1e-3 of its start (6 and 7 joints)."""
    law = _build(cls)
    for n in JOINT_COUNTS:
        law.reset()
        A, b, rng = _linear_plant(12, n, 5)
        q_goal = rng.uniform(-0.3, 0.3, n)
        s_d = A @ q_goal + b
        q = np.zeros(n)
        e0 = np.linalg.norm(A @ q + b - s_d)
        for _ in range(500):
            s = A @ q + b
            with _joints(cls, n):
                qdot = np.asarray(law.velocity(s, s_d, A, A))
            if qdot.shape != (n,) or not np.all(np.isfinite(qdot)):
                _fail(cls, f"returned {qdot!r} for a plant of {n} joints, expected a finite ({n},) vector")
            q = q + 0.1 * qdot
        e = np.linalg.norm(A @ q + b - s_d)
        if not e < 1e-3 * e0:
            _fail(
                cls, f"on a linear plant of {n} joints with the exact Jacobian the error went from {e0:.3g} to {e:.3g}"
            )


def check_control_rejects_bad_shapes(kind: str, cls) -> None:
    """Mismatched s, s_desired and J are a ValueError."""
    law = _build(cls)
    for n in JOINT_COUNTS:
        A, b, _ = _linear_plant(12, n, 6)
        try:
            law.velocity(b, b[:-1], A, A)
        except ValueError:
            continue
        _fail(cls, f"accepted s and s_desired of different shapes (J of {n} joints)")


def check_control_constrain(kind: str, cls) -> None:
    """``constrain(q, qdot, joint_limits, dt)`` returns a finite ``(n,)`` velocity inside the limits; at a limit,
    driving further out, it returns one or refuses with JointLimitError (6 and 7 joints)."""
    law = _build(cls)
    for n in JOINT_COUNTS:
        law.reset()
        with _joints(cls, n):
            _constrain(law, cls, n, 0.1)


def _constrain(law, cls, n: int, dt: float) -> None:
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
