"""Orthogonal exploratory motions through the robot's velocity interface (paper eq. 7-8)."""

from __future__ import annotations

from typing import Callable

import numpy as np

from uvservo.config import RunConfig
from uvservo.errors import LostFeaturesError
from uvservo.estimation.exploratory import exploratory_jacobian
from uvservo.interfaces import Robot

from .limits import MotionLimits, Watchdog
from .noise import robust_mean

__all__ = ["Explorer"]

#: halvings of an exploratory step that took points out of view
_RETRIES = 3


class Explorer:
    """Moves the robot for exploration and teaching views, and counts the joint travel.

    Every motion is a velocity command over one control period ``run.dt_s``;
    the robot is never teleported, so the same code runs on hardware.
    """

    def __init__(self, robot: Robot, run: RunConfig, limits: MotionLimits | None = None, watchdog: Watchdog | None = None):
        self.robot, self.run = robot, run
        #: the step bound and the joint box (None: neither is set), and the camera's watchdog
        self.limits = limits if limits is not None and (limits.active or limits.amplitude_rad is not None) else None
        self.watchdog = watchdog
        self.travel_rad = 0.0
        #: displacement of each exploratory motion and frames averaged at each pose (set from the resolved settings)
        self.step_rad = run.exploration_step_rad or 1e-3
        self.frames = run.exploration_frames or 1
        #: called after every motion (the sensing's :meth:`~uvservo.servo.Sensing.moved`: the next view is
        #: one captured after the motion ended); None: nothing is told
        self.on_move: Callable[[], None] | None = None

    def move_to(self, q_target: np.ndarray, notify: bool = True) -> None:
        """Drive the joints to ``q_target (n,)`` in one control period; then :attr:`on_move`, unless ``notify``
        is False."""
        dq = np.asarray(q_target, dtype=float) - self.robot.q
        if not dq.any():
            return
        dt = self.run.dt_s
        limits = self.limits
        if limits is None or not limits.active:
            self.robot.apply_velocity(dq / dt, dt)
        else:  # within the step bound: in equal steps; the box checked before the first
            if limits.box is not None:
                limits.check_box(np.asarray(q_target, dtype=float), "a move of the servo's own")
            steps = limits.steps(dq)
            for _ in range(steps):
                self.robot.apply_velocity(dq / (steps * dt), dt)
            dt = steps * dt
        if self.watchdog is not None:
            self.watchdog.advance(dt)
        self.travel_rad += float(np.abs(dq).sum())
        if notify and self.on_move is not None:
            self.on_move()

    def check_amplitude(self, amplitude_rad: float, what: str) -> None:
        """Refuse a motion of the servo's own beyond ``run.max_exploration_amplitude_rad`` (SafetyLimitError)."""
        if self.limits is not None:
            self.limits.check_amplitude(amplitude_rad, what)

    def _deltas(self, q0: np.ndarray, delta: float) -> tuple[np.ndarray, np.ndarray]:
        """Signed displacements (downward near an upper limit) and, per joint, whether central differences fit."""
        lower, upper = self.robot.joint_limits.T
        deltas = np.where(q0 + delta < upper, delta, -delta)
        central = (self.run.exploration == "central") & (q0 - delta > lower) & (q0 + delta < upper)
        return deltas, central

    def jacobian(
        self,
        measure: Callable[[], np.ndarray],
        on_sample: Callable[[np.ndarray, np.ndarray], None] | None = None,
        count: bool = True,
    ) -> np.ndarray:
        """``J (M, n)`` measured by one small motion per joint about the current q, and back.

        ``measure()`` gives ``s (M,)`` where the robot stands (robustly
        averaged over :attr:`frames`); ``on_sample(q, s)`` receives every sample
        (e.g. an estimator's ``update``). ``count=False`` leaves the motion
        out of :attr:`travel_rad` (evaluation-only measurements).
        """
        robot, frames = self.robot, self.frames

        def averaged() -> np.ndarray:
            if frames == 1:
                return measure()
            return robust_mean([measure() for _ in range(frames)])

        self.check_amplitude(self.step_rad, "an exploratory motion")
        travel = self.travel_rad
        q0 = robot.q
        s0 = averaged()
        deltas, central = self._deltas(q0, self.step_rad)

        def at(q: np.ndarray) -> np.ndarray:
            self.move_to(q)
            s = averaged()
            if on_sample is not None:
                on_sample(robot.q, s)
            return s

        # joint by joint, in order; joints next to a limit explore to one side only (forward
        # differences); a motion that takes points out of view is retried at half the step
        J = np.empty((s0.shape[0], q0.size))
        for j in range(q0.size):

            def at_joint(x: np.ndarray, j=j) -> np.ndarray:
                q = q0.copy()
                q[j] = x[0]
                return at(q)

            step = deltas[j]
            for attempt in range(_RETRIES + 1):
                try:
                    J[:, j] = exploratory_jacobian(
                        at_joint, q0[j : j + 1], step, central=bool(central[j]), s=None if central[j] else s0
                    )[:, 0]
                    break
                except LostFeaturesError:
                    if attempt == _RETRIES:
                        raise
                    step = step / 2.0
        self.move_to(q0)
        if on_sample is not None:
            on_sample(robot.q, s0)
        if not count:
            self.travel_rad = travel
        return J

    def dither(self, capture: Callable[[], np.ndarray], pairs: int, step_rad: float, seed: int):
        """Views at ``pairs`` pairs of opposite small displacements ``q0 +- d_k`` about the current q, and back.

        Each ``d_k (n,)`` is a random direction (seeded; no two alike, so no
        pose is seen twice) scaled to a root-mean-square joint motion of
        ``step_rad``: enough to shift the points by a pixel or two, so that
        errors of the image that depend on the pose (pixel quantization,
        rendering) change, while the image motion stays linear in ``d_k``.

        Returns
        -------
        d : (pairs, n) array, rad, the displacements as measured by the joints (half of ``q+ - q-``)
        plus, minus : (pairs, N, 2) arrays, px, the points at ``q0 + d_k`` and ``q0 - d_k``
        """
        q0 = self.robot.q
        lower, upper = self.robot.joint_limits.T
        # joints within a step of a limit stay still
        free = (q0 - step_rad > lower) & (q0 + step_rad < upper)
        directions = np.random.default_rng(seed).normal(size=(pairs, q0.size)) * free
        norms = np.linalg.norm(directions, axis=1, keepdims=True)
        directions *= step_rad * np.sqrt(max(int(free.sum()), 1)) / np.where(norms > 0, norms, 1.0)
        if self.limits is not None and self.limits.amplitude_rad is not None:
            # a dithered view within the bound: a direction reaching past it is shortened to it
            largest = np.max(np.abs(directions), axis=1, keepdims=True)
            cap = self.limits.amplitude_rad
            directions *= np.where(largest > cap, cap / np.where(largest > 0, largest, 1.0), 1.0)
        d, plus, minus = [], [], []
        for step in directions:
            self.move_to(q0 + step)
            q_plus = self.robot.q
            plus.append(capture())
            self.move_to(q0 - step)
            d.append(0.5 * (q_plus - self.robot.q))
            minus.append(capture())
        self.move_to(q0)
        return np.array(d), np.array(plus), np.array(minus)

    def views(self, capture: Callable[[], np.ndarray], baseline_rad: float) -> list[np.ndarray]:
        """Views ``(N, 2)`` after moving each joint by ``baseline_rad`` from the current q, and back.

        Views in which a point is missing are left out.
        """
        if baseline_rad <= 0:
            return []
        self.check_amplitude(baseline_rad, "an auxiliary teaching view")
        q0 = self.robot.q
        deltas, _ = self._deltas(q0, baseline_rad)
        views = []
        for j in range(q0.size):
            step = np.zeros(q0.size)
            step[j] = deltas[j]
            self.move_to(q0 + step)
            pts = capture()
            if np.all(np.isfinite(pts)):
                views.append(pts)
        self.move_to(q0)
        return views
