"""Teaching that outlives the process: what the robot saw and did at the goal, and its replay.

A run's :class:`~uvservo.servo.Teaching` depends on the initial view (the
projective frame of the trifocal, epipolar and homography features is fixed
from the initial, desired and auxiliary views; ``s_desired`` and
``J_desired`` are in that frame). Teaching once and servoing from anywhere
therefore keeps what only the goal gives, measured once with the robot
standing there: the image noise (still frames and dithered views), every
joint reading and every capture of the goal's teaching (the desired frames,
the auxiliary views, the exploratory views about the goal), in order. A
servo run shows the start view where the robot stands and replays the
goal's readings and captures through the same code that teaches in one
process (:meth:`Servo.teach_goal`), with no motion: the teaching it gives
is the one teaching by showing would give from that start, bit for bit
when the images are the same.

At teaching, an exploratory view with a point out of view counts as lost
(its motion is retried at half the step); the replay loses the same views.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uvservo.errors import DegenerateGeometryError, LostFeaturesError

from .noise import Settings
from .sensing import Sensing

__all__ = ["GoalRecording", "RecordingRobot", "RecordingSensing", "ReplayRobot", "ReplaySensing"]


@dataclass(frozen=True)
class GoalRecording:
    """What teaching at the goal recorded.

    Attributes
    ----------
    settings : Settings
        Resolved from the image noise measured at the goal.
    q_desired : (n,) array, rad, the joints where the goal was shown
    joint_limits : (n, 2) array, rad, the robot's limits as it reported them
    ids : (N,) int array, the point ids, in the order of every capture
    q_reads : (R, n) array, rad, every joint reading of the goal's teaching, in order
    captures : (C, N, 2) array, px, every capture of the goal's teaching, in order (NaN where a point was missing)
    lost : (C,) bool array, the captures whose exploratory motion was retried (a point out of view)
    points_desired : (N, 2) array, px, the goal view (the robust mean of its frames)
    auxiliary : (A, N, 2) array, px, the auxiliary views about the goal
    sample_q : (K, n) array, rad, the joints of the exploratory samples about the goal
    sample_points : (K, N, 2) array, px, their views (averaged frames)
    noise : dict
        ``frame_noise_px`` and ``dither_noise_px`` as measured.
    timing : dict or None
        The camera's latency and frame period measured at the goal
        (:meth:`uvservo.servo.latency.LatencyProbe.as_dict`); None: the camera
        gave no timestamps.
    """

    settings: Settings
    q_desired: np.ndarray
    joint_limits: np.ndarray
    ids: np.ndarray
    q_reads: np.ndarray
    captures: np.ndarray
    lost: np.ndarray
    points_desired: np.ndarray
    auxiliary: np.ndarray
    sample_q: np.ndarray
    sample_points: np.ndarray
    noise: dict
    timing: dict | None = None


class RecordingRobot:
    """The robot, its joint readings kept in order (teaching at the goal)."""

    def __init__(self, robot):
        self.robot = robot
        self.reads: list[np.ndarray] = []

    @property
    def n_joints(self) -> int:
        return self.robot.n_joints

    @property
    def joint_limits(self) -> np.ndarray:
        return self.robot.joint_limits

    @property
    def q(self) -> np.ndarray:
        q = np.asarray(self.robot.q, dtype=float)
        self.reads.append(q.copy())
        return q

    def apply_velocity(self, qdot: np.ndarray, dt: float) -> None:
        self.robot.apply_velocity(qdot, dt)


class RecordingSensing(Sensing):
    """The loop's sensing, every capture kept in order; :meth:`exploratory_points` loses views with a point missing."""

    def __init__(self, sensing: Sensing):
        self.inner = sensing
        self.captures: list[np.ndarray] = []
        self.lost: list[bool] = []

    @property
    def ids(self):
        return self.inner.ids

    def points(self) -> np.ndarray:
        p = np.array(self.inner.points(), dtype=float)
        self.captures.append(p)
        self.lost.append(False)
        return p

    def exploratory_points(self) -> np.ndarray:
        """The points as the measure of an exploratory motion: ``(N * 2,)``; LostFeaturesError if one is missing."""
        p = self.points()
        if not np.isfinite(p).all():
            self.lost[-1] = True
            raise LostFeaturesError("a target point left the view during an exploratory motion at teaching")
        return p.ravel()


class ReplayRobot:
    """A robot that gives the recorded joint readings in order and does not move."""

    def __init__(self, recording: GoalRecording):
        self._reads = recording.q_reads
        self._limits = recording.joint_limits
        self._next = 0

    @property
    def n_joints(self) -> int:
        return self._limits.shape[0]

    @property
    def joint_limits(self) -> np.ndarray:
        return self._limits.copy()

    @property
    def q(self) -> np.ndarray:
        if self._next >= len(self._reads):
            raise DegenerateGeometryError(
                "the teaching's recorded joint readings ran out while it was replayed: the teaching does not fit "
                "this uvservo (teach again)"
            )
        q = self._reads[self._next].copy()
        self._next += 1
        return q

    def apply_velocity(self, qdot: np.ndarray, dt: float) -> None:
        """Nothing moves: the motion was made at teaching."""


class ReplaySensing(Sensing):
    """Sensing that gives the recorded captures in order; a capture lost at teaching raises LostFeaturesError again."""

    def __init__(self, recording: GoalRecording):
        self.ids = recording.ids
        self._captures, self._lost = recording.captures, recording.lost
        self._next = 0
        self.last_observation = self.last_extracted = None

    def reset(self) -> None:
        """The recorded point order stays."""

    def points(self) -> np.ndarray:
        k = self._next
        if k >= len(self._captures):
            raise DegenerateGeometryError(
                "the teaching's recorded views ran out while it was replayed: the feature lost views at the goal "
                "that teaching found whole (teach again, with every point in view)"
            )
        self._next += 1
        if self._lost[k]:
            raise LostFeaturesError("a target point left the view during an exploratory motion at teaching")
        return self._captures[k].copy()
