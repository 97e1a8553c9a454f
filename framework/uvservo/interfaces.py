"""The six component interfaces and the data that passes between them.

Array conventions, declared once for the whole library:

- image points ``(N, 2)`` float pixels; a missing point is a row of NaN;
- joint vectors ``(n,)`` radians, joint velocities ``(n,)`` rad/s;
- feature vectors ``(M,)``; Jacobians ``(M, n)``;
- poses are ``(4, 4)`` homogeneous transforms named for their frames:
  ``T_world_cam`` is the camera's pose in the world frame.

Every component is built from a frozen pydantic config (``Config`` class
attribute) and keeps it as ``self.config``; one that needs runtime objects
besides its config (a driver, a device handle) names them in
``required_resources`` and gets them as ``self.resources``; ``close()``
releases them (see :class:`uvservo.component.Component`). The table of kinds
that maps each interface to its registry key, entry-point group and config
table is :data:`uvservo.kinds.KINDS`.

The six interfaces are shaped like hardware: a robot reads its joint angles
and takes joint velocities, a camera captures an image. Nothing here knows a
pose, a scene or inverse kinematics; the simulation adds those through its own
interfaces in :mod:`uvservo.sim`, which the servo loop never imports.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar, Sequence

import numpy as np

from uvservo.component import Component

__all__ = [
    "Component",
    "Observation",
    "ImagePoints",
    "Robot",
    "Camera",
    "FeatureExtractor",
    "ProjectiveFeature",
    "JacobianEstimator",
    "ControlLaw",
]


# ---------------------------------------------------------------- data types


@dataclass(frozen=True)
class Observation:
    """What a camera returns for one capture.

    Attributes
    ----------
    image_size : (width, height) pixels
    points : (N, 2) array or None
        Projected points in pixels, NaN where not visible (point cameras).
    ids : (N,) int array or None
        Identifiers of ``points``.
    image : (H, W) or (H, W, 3) uint8 array or None
        A rendered image (image cameras).
    timestamp_s : float or None
        When the frame was captured, in seconds on the camera's own clock
        (monotonic; None where the camera gives no time).
    """

    image_size: tuple[int, int]
    points: np.ndarray | None = None
    ids: np.ndarray | None = None
    image: np.ndarray | None = None
    timestamp_s: float | None = None


@dataclass(frozen=True)
class ImagePoints:
    """Image points with stable ids, as a feature extractor returns them.

    Attributes
    ----------
    xy : (N, 2) float array, pixels; NaN rows where missing
    ids : (N,) int array
    missing : (N,) bool array
    """

    xy: np.ndarray
    ids: np.ndarray
    missing: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self):
        xy = np.asarray(self.xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"ImagePoints.xy must have shape (N, 2), got {xy.shape}")
        ids = np.asarray(self.ids, dtype=int)
        if ids.shape != (len(xy),):
            raise ValueError(f"ImagePoints.ids must have shape ({len(xy)},), got {ids.shape}")
        if self.missing is not None:
            missing = np.asarray(self.missing, bool)
        else:
            flat = xy.ravel()
            # x . x is finite exactly when x is (barring overflow, where the elementwise test decides)
            if math.isfinite(float(flat.dot(flat))):
                missing = np.zeros(len(xy), dtype=bool)
            else:
                missing = ~np.all(np.isfinite(xy), axis=1)
        if missing.shape != (len(xy),):
            raise ValueError(f"ImagePoints.missing must have shape ({len(xy)},), got {missing.shape}")
        if missing.any():
            xy = xy.copy()
            xy[missing] = np.nan
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "missing", missing)

    def aligned(self, ids: np.ndarray) -> np.ndarray:
        """Points ``(len(ids), 2)`` in the order of ``ids``; NaN for ids not seen.

        The result may share memory with ``xy``: do not modify it in place.
        """
        if len(ids) == len(self.ids) and np.array_equal(ids, self.ids):
            return self.xy
        out = np.full((len(ids), 2), np.nan)
        index = {int(i): k for k, i in enumerate(self.ids)}
        for row, i in enumerate(ids):
            k = index.get(int(i))
            if k is not None:
                out[row] = self.xy[k]
        return out


# ---------------------------------------------------------------- interfaces


class Robot(Component):
    """A manipulator commanded in joint velocity, as a real arm's controller is.

    It reports its joint angles and takes velocity commands; it knows nothing
    of where its camera is. A simulated robot adds pose, IK and teleporting
    through :class:`uvservo.sim.SimulatedRobot`.
    """

    @property
    @abstractmethod
    def n_joints(self) -> int:
        """Number of joints n."""

    @property
    @abstractmethod
    def joint_limits(self) -> np.ndarray:
        """``(n, 2)`` lower and upper joint limits, radians."""

    @property
    @abstractmethod
    def q(self) -> np.ndarray:
        """``(n,)`` current joint positions, radians (a copy)."""

    @abstractmethod
    def apply_velocity(self, qdot: np.ndarray, dt: float) -> None:
        """Apply joint velocity ``qdot (n,)`` rad/s for ``dt`` seconds.

        Raises ValueError for a non-finite or mis-shaped command and
        :class:`~uvservo.errors.JointLimitError`, without moving, for a step
        past a joint limit.
        """

    def stop(self) -> None:
        """Command zero velocity."""
        self.apply_velocity(np.zeros(self.n_joints), 0.0)


class Camera(Component):
    """Captures what the camera sees now, as a real camera does.

    A simulated camera gets its pose and the scene from the world it is
    attached to (:class:`uvservo.sim.SimulatedCamera`), never from the loop.
    """

    @property
    @abstractmethod
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` in pixels."""

    @abstractmethod
    def capture(self) -> Observation:
        """One observation of the camera's current view."""


class FeatureExtractor(Component):
    """Turns an observation into image points with stable ids."""

    @abstractmethod
    def extract(self, observation: Observation) -> ImagePoints:
        """Image points of ``observation``; missing ones flagged."""

    def reset(self) -> None:
        """Start a run; forget any tracking state."""


class ProjectiveFeature(Component):
    """Maps (initial, current, desired) point sets to a feature vector ``s (M,)``.

    Point sets are ``(N, 2)`` pixel arrays aligned by point id, NaN rows where
    a point is missing. A feature owns its scale and sign conventions: it may
    keep state between calls (e.g. the previous estimate's sign) and is reset
    by :meth:`start`.
    """

    #: ``(N,)`` bool, the points the last :meth:`compute` used when it rejected some as outliers (a
    #: robust feature sets it); None when it used every visible point
    last_inliers: np.ndarray | None = None

    @abstractmethod
    def compute(self, initial: np.ndarray, current: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """Feature vector ``s (M,)`` of the current view.

        Raises :class:`~uvservo.errors.LostFeaturesError` when points it needs
        are missing and :class:`~uvservo.errors.DegenerateGeometryError` when
        they do not determine the feature.
        """

    def view_features(self, initial: np.ndarray, views: Sequence[np.ndarray], desired: np.ndarray) -> list[np.ndarray]:
        """Feature vectors ``s (M,)`` of virtual views ``(N, 2)`` that no camera took (a path's intermediate goals).

        Called after :meth:`start`. A feature that keeps state between the
        loop's views (a tracked sign, the last camera for a hidden point,
        a random stream) overrides this so that virtual views leave that
        state alone; the default calls :meth:`compute` on each.
        """
        return [self.compute(initial, v, desired) for v in views]

    def start(self, initial: np.ndarray, desired: np.ndarray, auxiliary: Sequence[np.ndarray] = ()) -> np.ndarray:
        """Begin a run; return the desired feature vector ``s_desired (M,)``.

        ``auxiliary`` holds further views ``(N, 2)`` of the target taken
        during teaching by exploratory motions about the desired
        configuration; features that need a third view to fix a projective
        frame use them. The default computes ``s`` for current = desired;
        features for which that is ill-posed override this.
        """
        return self.compute(initial, desired, desired)


class JacobianEstimator(Component):
    """Estimates the feature Jacobian ``J = ds/dq (M, n)`` online from samples."""

    #: True for an estimator that computes ``J`` from a calibrated model (intrinsics, hand-eye transform,
    #: kinematics) instead of learning it from samples, such as the calibrated baselines. The loop then runs
    #: no exploratory motions for it (neither at the goal nor in the loop), takes ``J_desired`` from it
    #: (``reset``, ``update(q_desired, s_desired)``, ``jacobian(q_desired)``) and does not whiten the features,
    #: since the model's Jacobian is in the feature's own coordinates.
    analytic: ClassVar[bool] = False

    @abstractmethod
    def reset(self, n_joints: int, n_features: int) -> None:
        """Start a run: forget all samples and size the estimate."""

    @abstractmethod
    def update(self, q: np.ndarray, s: np.ndarray) -> None:
        """Feed one sample: joints ``q (n,)`` and features ``s (M,)``."""

    @abstractmethod
    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Estimate ``J (M, n)`` at joints ``q (n,)``.

        Raises :class:`~uvservo.errors.SingularJacobianError` when there is
        no usable estimate yet.
        """

    def set_noise(self, feature_noise: np.ndarray) -> None:
        """The standard deviation ``(M,)`` of each feature of one frame, measured at teaching (zeros: no noise).

        Called after :meth:`reset`. Estimators use it to weigh samples and to
        judge predictions against the noise; the default ignores it.
        """

    def needs_exploration(self, q: np.ndarray) -> bool:
        """Whether the estimator asks for orthogonal exploratory motions at ``q``."""
        return False

    def initialize(self, q: np.ndarray, s: np.ndarray, J: np.ndarray) -> None:
        """Seed with ``J (M, n)`` measured by exploratory motions at ``(q, s)``."""

    def add_reference_samples(self, q: np.ndarray, s: np.ndarray) -> None:
        """Samples ``q (K, n)`` rad, ``s (K, M)`` measured at teaching about the goal (averaged frames).

        Called once per run, after :meth:`reset` and :meth:`set_noise`, with
        the exploratory samples taken about the desired configuration, in the
        loop's feature coordinates. An estimator that fits a neighbourhood of
        samples keeps them for every fit within reach and never evicts them;
        the default ignores them.
        """


class ControlLaw(Component):
    """Computes a joint velocity from the feature error and Jacobians."""

    @abstractmethod
    def velocity(
        self,
        s: np.ndarray,
        s_desired: np.ndarray,
        J: np.ndarray,
        J_desired: np.ndarray | None,
    ) -> np.ndarray:
        """Joint velocity ``qdot (n,)`` rad/s for features ``s (M,)``, goal
        ``s_desired (M,)``, current estimate ``J (M, n)`` and desired
        Jacobian ``J_desired (M, n)`` (None when unavailable)."""

    def constrain(self, q: np.ndarray, qdot: np.ndarray, joint_limits: np.ndarray, dt: float) -> np.ndarray:
        """Adapt ``qdot (n,)`` to the joint limits ``(n, 2)`` from ``q (n,)``
        over ``dt``; the default leaves it as it is (the robot refuses a step
        past a limit)."""
        return qdot

    def reset(self) -> None:
        """Start a run."""
