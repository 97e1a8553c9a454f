"""The joint state the simulated robots share (not a component).

:class:`JointStateRobot` keeps a robot's joint positions, limits and start,
and gives the properties of :class:`~uvservo.interfaces.Robot` and
:class:`~uvservo.sim.SimulatedRobot` that only read them, and the checks of
every command (:meth:`JointStateRobot._joint_vector`,
:meth:`JointStateRobot._check_within_limits`, :meth:`JointStateRobot._step`);
each robot still moves its joints and computes its camera pose itself.
:func:`finite_fields` is the config validator the robots' configs share.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import field_validator

from uvservo.errors import JointLimitError
from uvservo.interfaces import Robot
from uvservo.sim import SimulatedRobot

__all__ = ["JointStateRobot", "finite_fields"]


def finite_fields(*names: str):
    """A pydantic field validator of a config: every number of the fields ``names`` (tuples) is finite."""

    def check(cls, value):
        if not all(math.isfinite(v) for v in value):
            raise ValueError(f"expected finite numbers, got {value}")
        return value

    return field_validator(*names)(check)


def _copy_of(attribute: str, doc: str) -> property:
    """A read-only property returning a copy of the array ``self.<attribute>``."""
    return property(lambda self: getattr(self, attribute).copy(), doc=doc)


class JointStateRobot(Robot, SimulatedRobot):
    """A robot whose state is its joint positions ``self._q (n,)``, within ``self._limits (n, 2)``.

    Subclasses call :meth:`_init_joints` in their constructor.
    """

    def _init_joints(self, limits: np.ndarray, q_start: np.ndarray, names=None) -> None:
        """Set the joint limits ``(n, 2)``, the start ``(n,)`` and, optionally, the joints' names (which the
        errors then give), and place the joints at the start."""
        self._limits = np.asarray(limits, dtype=float)
        self._q_start = np.asarray(q_start, dtype=float)
        self._q = self._q_start.copy()
        self._joint_names = None if names is None else tuple(names)
        # the limits as floats, for the check of every command
        self._lo, self._hi = self._limits[:, 0].tolist(), self._limits[:, 1].tolist()

    @property
    def n_joints(self) -> int:
        return len(self._limits)

    joint_limits = _copy_of("_limits", "``(n, 2)`` lower and upper joint limits, rad (m for a translation)")
    q = _copy_of("_q", "``(n,)`` current joint positions (a copy)")
    q_start = _copy_of("_q_start", "``(n,)`` the configuration a run starts from (a copy)")

    def _joint_label(self, k: int) -> str:
        """``"joint 3"``, or ``"joint 3 (panda_joint3)"`` for a robot whose joints have names."""
        return f"joint {k + 1}" if self._joint_names is None else f"joint {k + 1} ({self._joint_names[k]})"

    def _joint_vector(self, value, name: str) -> np.ndarray:
        """``value`` as a finite float ``(n,)`` vector; ValueError naming ``name`` and the joints at fault."""
        n = len(self._limits)
        try:
            v = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a numeric array of shape ({n},), got {value!r}") from None
        if v.shape != (n,):
            of = "" if self._joint_names is None else f" (one value per joint of {list(self._joint_names)})"
            raise ValueError(f"{name} must have shape ({n},){of}, got shape {v.shape}")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            which = (bad + 1).tolist() if self._joint_names is None else [self._joint_names[k] for k in bad]
            raise ValueError(f"{name} must be finite; joint(s) {which} are {v[bad].tolist()}")
        return v

    def _check_within_limits(self, q: np.ndarray, what: str) -> None:
        """JointLimitError naming ``what`` and every joint of ``q (n,)`` rad outside its limits."""
        lo, hi = self._limits[:, 0], self._limits[:, 1]
        bad = np.flatnonzero((q < lo) | (q > hi))
        if bad.size:
            parts = []
            for k in bad:
                side, lim = ("lower", lo[k]) if q[k] < lo[k] else ("upper", hi[k])
                parts.append(
                    f"{self._joint_label(k)} would reach {math.degrees(q[k]):.3f} deg, beyond its {side} limit "
                    f"{math.degrees(lim):.3f} deg ({q[k]:.6f} vs {lim:.6f} rad)"
                )
            raise JointLimitError(f"{what}: " + "; ".join(parts))

    def _reset_joints(self, q) -> None:
        """Set the joints to ``q (n,)`` rad, checked: ValueError for a wrong shape or non-finite values,
        JointLimitError outside the limits."""
        q = self._joint_vector(q, "q")
        self._check_within_limits(q, "reset")
        self._q = q.copy()

    @staticmethod
    def _duration(dt) -> float:
        """``dt`` as a float number of seconds, finite and >= 0; ValueError otherwise."""
        if type(dt) is not float:
            try:
                dt = float(dt)
            except (TypeError, ValueError):
                raise ValueError(f"dt must be a number of seconds, got {dt!r}") from None
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt must be finite and >= 0 seconds, got {dt}")
        return dt

    def _step(self, qdot, dt) -> tuple[np.ndarray, float, np.ndarray]:
        """``(qdot (n,) rad/s, dt s, q_next (n,) rad)`` of the command ``qdot`` for ``dt``, checked.

        Raises ValueError for a wrong shape, non-finite values or a negative ``dt``, and JointLimitError
        when ``q_next = q + qdot dt`` leaves the joint limits.
        """
        # the usual command, a finite float (n,) array, checked on floats; anything else the long way
        if not (
            type(qdot) is np.ndarray and qdot.dtype == np.float64 and qdot.shape == (len(self._lo),)
            and math.isfinite(float(qdot @ qdot))
        ):
            qdot = self._joint_vector(qdot, "qdot")
        dt = self._duration(dt)
        q_next = self._q + qdot * dt
        if not all(lo <= v <= hi for v, lo, hi in zip(q_next.tolist(), self._lo, self._hi)):
            self._check_within_limits(q_next, "apply_velocity")
        return qdot, dt, q_next
