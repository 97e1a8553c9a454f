"""The joint state the kinematically simulated robots share (not a component).

:class:`JointStateRobot` keeps a robot's joint positions, limits and start,
and gives the properties of :class:`~uvservo.interfaces.Robot` and
:class:`~uvservo.sim.SimulatedRobot` that only read them; each robot still
moves its joints and computes its camera pose itself, checking commands with
:meth:`JointStateRobot._joint_vector` and :meth:`JointStateRobot._check_within_limits`.
"""

from __future__ import annotations

import math

import numpy as np

from uvservo.errors import JointLimitError
from uvservo.interfaces import Robot
from uvservo.sim import SimulatedRobot

__all__ = ["JointStateRobot"]


def _copy_of(attribute: str, doc: str) -> property:
    """A read-only property returning a copy of the array ``self.<attribute>``."""
    return property(lambda self: getattr(self, attribute).copy(), doc=doc)


class JointStateRobot(Robot, SimulatedRobot):
    """A robot whose state is its joint positions ``self._q (n,)``, within ``self._limits (n, 2)``.

    Subclasses call :meth:`_init_joints` in their constructor.
    """

    def _init_joints(self, limits: np.ndarray, q_start: np.ndarray) -> None:
        """Set the joint limits ``(n, 2)`` and the start ``(n,)``, and place the joints there."""
        self._limits = np.asarray(limits, dtype=float)
        self._q_start = np.asarray(q_start, dtype=float)
        self._q = self._q_start.copy()

    @property
    def n_joints(self) -> int:
        return len(self._limits)

    joint_limits = _copy_of("_limits", "``(n, 2)`` lower and upper joint limits, rad (m for a translation)")
    q = _copy_of("_q", "``(n,)`` current joint positions (a copy)")
    q_start = _copy_of("_q_start", "``(n,)`` the configuration a run starts from (a copy)")

    def _joint_vector(self, value, name: str) -> np.ndarray:
        """``value`` as a finite float ``(n,)`` vector; ValueError naming ``name`` and the joints at fault."""
        n = len(self._limits)
        try:
            v = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a numeric array of shape ({n},), got {value!r}") from None
        if v.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got shape {v.shape}")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise ValueError(f"{name} must be finite; joint(s) {(bad + 1).tolist()} are {v[bad].tolist()}")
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
                    f"joint {k + 1} would reach {math.degrees(q[k]):.3f} deg, beyond its {side} limit "
                    f"{math.degrees(lim):.3f} deg ({q[k]:.6f} vs {lim:.6f} rad)"
                )
            raise JointLimitError(f"{what}: " + "; ".join(parts))
