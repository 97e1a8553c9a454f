"""The limits a person next to an arm expects, applied to every command before the robot sees it.

- :class:`MotionLimits`: ``run.max_joint_step_rad`` scales a command down to
  the largest joint change per command (every joint by the same factor, so
  the direction is kept, as an arm controller does); ``run.joint_box_rad``
  ends the run, before the robot moves, when a command would take a joint
  out of the box (status ``joint_limit``, naming the joint);
  ``run.max_exploration_amplitude_rad`` refuses a motion of the servo's own
  beyond it (status ``safety_limit``).
- :class:`Confirmation`: the callback asked before every motion the servo
  starts on its own (teaching moves, exploration episodes, the run itself);
  an answer other than True ends the run with the status ``declined``.
- :class:`Watchdog`: a camera that delivers no fresh frame (a new
  ``Observation.timestamp_s``) within ``run.watchdog_s`` ends the run with
  the status ``stale_frames``.

With none of them set the loop runs exactly as without this module.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import numpy as np

from uvservo.config import RunConfig
from uvservo.errors import ConfigError, DeclinedError, JointBoxError, SafetyLimitError, StaleFramesError

__all__ = [
    "MotionLimits",
    "Confirmation",
    "Watchdog",
    # the faults these raise, defined in uvservo.errors beside the others
    "SafetyLimitError",
    "DeclinedError",
    "StaleFramesError",
    "JointBoxError",
]


class MotionLimits:
    """``run.max_joint_step_rad`` and ``run.joint_box_rad``, applied to one command at a time.

    Parameters
    ----------
    run : RunConfig
    n_joints : int
        The robot's joints; a box of another length is a ConfigError-like
        fault at the first command (:class:`JointBoxError`).
    """

    def __init__(self, run: RunConfig, n_joints: int):
        self.max_step_rad = run.max_joint_step_rad
        self.box = None if run.joint_box_rad is None else np.asarray(run.joint_box_rad, dtype=float)
        self.amplitude_rad = run.max_exploration_amplitude_rad
        self.n_joints = n_joints
        if self.box is not None and self.box.shape != (n_joints, 2):
            raise ConfigError(
                f"run.joint_box_rad has {len(self.box)} (lower, upper) rows; the robot has {n_joints} joints"
            )

    @property
    def active(self) -> bool:
        """Whether a command can be changed or refused (a step bound or a box is set)."""
        return self.max_step_rad is not None or self.box is not None

    def command(self, q: np.ndarray, qdot: np.ndarray, dt: float) -> np.ndarray:
        """``qdot (n,)`` rad/s scaled to the step bound over ``dt`` s; :class:`JointBoxError` if it leaves the box."""
        step = qdot * dt
        if self.max_step_rad is not None:
            largest = float(np.max(np.abs(step))) if step.size else 0.0
            if largest > self.max_step_rad:
                scale = self.max_step_rad / largest
                qdot, step = qdot * scale, step * scale
        if self.box is not None:
            self.check_box(q + step, "a command")
        return qdot

    def check_box(self, q_next: np.ndarray, what: str) -> None:
        """:class:`JointBoxError` naming every joint of ``q_next (n,)`` rad outside ``run.joint_box_rad``."""
        lo, hi = self.box[:, 0], self.box[:, 1]
        bad = np.flatnonzero((q_next < lo) | (q_next > hi))
        if bad.size:
            parts = [
                f"joint {k + 1} would reach {q_next[k]:.6f} rad, outside run.joint_box_rad "
                f"[{lo[k]:.6f}, {hi[k]:.6f}] rad"
                for k in bad
            ]
            raise JointBoxError(f"{what} refused before the robot moved: " + "; ".join(parts))

    def steps(self, dq: np.ndarray) -> int:
        """How many commands a move of ``dq (n,)`` rad takes within the step bound (1 without one)."""
        if self.max_step_rad is None or not dq.size:
            return 1
        return max(1, math.ceil(float(np.max(np.abs(dq))) / self.max_step_rad - 1e-12))

    def check_amplitude(self, amplitude_rad: float, what: str) -> None:
        """:class:`SafetyLimitError` when a motion of the servo's own displaces a joint by more than the bound."""
        cap = self.amplitude_rad
        if cap is not None and amplitude_rad > cap * (1 + 1e-12):
            raise SafetyLimitError(
                f"{what} would displace a joint by {amplitude_rad:.6g} rad, beyond run.max_exploration_amplitude_rad "
                f"= {cap:.6g} rad; refused before the robot moved (set run.exploration_step_rad within the bound)"
            )


class Confirmation:
    """Asks ``confirm(description)`` before a motion the servo starts on its own; None asks nothing.

    ``description`` is one line saying what will move and how far, e.g.
    ``"exploration episode at step 12: 6 joints by +-0.001 rad and back"``.
    """

    def __init__(self, confirm: Callable[[str], bool] | None):
        self.confirm = confirm

    def __call__(self, description: str) -> None:
        if self.confirm is None:
            return
        answer = self.confirm(description)
        if answer is not True:
            raise DeclinedError(f"declined: {description}")


class Watchdog:
    """Stops a run whose camera repeats its last frame for longer than ``limit_s``.

    A frame is fresh when its ``timestamp_s`` differs from the last one (or
    is None: such a camera cannot be judged). Stale time is the longer of the
    wall clock (``clock``, seconds) and the commands' periods sent since the
    last fresh frame (:meth:`advance`), so that a simulation, which sends
    commands faster than real time, is judged as the arm would be.
    """

    def __init__(self, limit_s: float | None, clock: Callable[[], float] = time.monotonic):
        self.limit_s = limit_s
        self.clock = clock
        self.reset()

    def reset(self) -> None:
        self._last: float | None = None
        self._fresh_at = self.clock() if self.limit_s is not None else 0.0
        self._commanded_s = 0.0

    def advance(self, dt: float) -> None:
        """A command of ``dt`` seconds was sent."""
        self._commanded_s += dt

    def observe(self, timestamp_s: float | None) -> None:
        """Note a frame's timestamp; :class:`StaleFramesError` when frames have been stale too long."""
        if self.limit_s is None:
            return
        if timestamp_s is None or timestamp_s != self._last:
            self._last = timestamp_s
            self._fresh_at, self._commanded_s = self.clock(), 0.0
            return
        stale = max(self.clock() - self._fresh_at, self._commanded_s)
        if stale > self.limit_s:
            raise StaleFramesError(
                f"no fresh frame for {stale:.3g} s (the camera repeated timestamp {timestamp_s!r}); "
                f"run.watchdog_s = {self.limit_s:g} s"
            )
