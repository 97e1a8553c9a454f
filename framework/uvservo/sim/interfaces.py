"""What only a simulator can do: know poses and the scene, place the robot anywhere, solve IK.

Simulated robots and cameras implement these beside the hardware interfaces
of :mod:`uvservo.interfaces`; the servo loop never calls them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from uvservo.interfaces import Observation

__all__ = ["Scene", "SimulatedRobot", "SimulatedCamera", "CameraMount"]


@dataclass(frozen=True)
class Scene:
    """What the camera looks at: target points in the world frame.

    Attributes
    ----------
    points_world : (N, 3) array, metres
    ids : (N,) int array, stable point identifiers
    tags : object, optional
        The tag target whose corners the points are (a
        ``uvservo_plugins.tags.TagTarget``: its faces' textures and poses),
        for a camera that draws it; None for marker points.
    T_world_target : (4, 4) array, optional
        The rigid target's pose in the world, metres: ``points_world`` are
        the target's own points (``tags.points`` for a tag target) placed
        there. Always set with ``tags``; a target the robot carries has it
        too.
    """

    points_world: np.ndarray
    ids: np.ndarray = None  # type: ignore[assignment]
    tags: Any = None
    T_world_target: np.ndarray | None = None

    def __post_init__(self):
        pts = np.asarray(self.points_world, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"Scene.points_world must have shape (N, 3), got {pts.shape}")
        object.__setattr__(self, "points_world", pts)
        ids = np.arange(len(pts)) if self.ids is None else np.asarray(self.ids, dtype=int)
        if ids.shape != (len(pts),):
            raise ValueError(f"Scene.ids must have shape ({len(pts)},), got {ids.shape}")
        object.__setattr__(self, "ids", ids)
        if self.tags is not None and self.T_world_target is None:
            raise ValueError("Scene.tags needs Scene.T_world_target, the tag target's pose in the world")
        if self.T_world_target is not None:
            T = np.asarray(self.T_world_target, dtype=float)
            if T.shape != (4, 4) or not np.isfinite(T).all():
                raise ValueError(f"Scene.T_world_target must be a finite (4, 4) transform, got shape {T.shape}")
            object.__setattr__(self, "T_world_target", T)


class SimulatedRobot(ABC):
    """The simulator's side of a robot: ground truth and set-up."""

    @property
    @abstractmethod
    def q_start(self) -> np.ndarray:
        """``(n,)`` the configuration a simulated run starts from, radians."""

    @abstractmethod
    def reset(self, q: np.ndarray) -> None:
        """Place the robot at joints ``q (n,)`` instantly (set-up, never during a run)."""

    @abstractmethod
    def camera_pose(self) -> np.ndarray:
        """``(4, 4)`` true camera pose ``T_world_cam``."""

    @abstractmethod
    def inverse_kinematics(self, T_world_cam: np.ndarray, q_seed: np.ndarray) -> np.ndarray:
        """Joints ``(n,)`` that put the camera at ``T_world_cam (4, 4)``, continuous with ``q_seed``.

        Raises :class:`~uvservo.errors.UnreachableError` when no solution
        within the joint limits is found.
        """


class CameraMount(Protocol):
    """Where a simulated camera is and what it sees: a :class:`~uvservo.sim.World`, or a test's stand-in."""

    scene: Scene

    def camera_pose(self) -> np.ndarray: ...


class SimulatedCamera(ABC):
    """The simulator's side of a camera: it renders a scene from a pose.

    :meth:`capture` renders the scene of the mount it is attached to, from
    the mount's camera pose; the loop never passes a pose.
    """

    _mount: CameraMount | None = None
    #: ``(4, 4)`` the true pose of the last capture (ground truth for the simulation's record)
    last_pose: np.ndarray | None = None
    #: the scene of the last capture (ground truth: where a carried target was)
    last_scene: Scene | None = None

    @abstractmethod
    def render(self, T_world_cam: np.ndarray, scene: Scene) -> Observation:
        """Observe ``scene`` from pose ``T_world_cam (4, 4)``."""

    def reseed(self, seed: int | None) -> None:
        """Reseed any simulated noise (a simulated run does so before teaching)."""

    def attach(self, mount: CameraMount | None) -> None:
        """Attach to ``mount``; captures then follow its camera pose and show its scene."""
        self._mount = mount

    def capture(self) -> Observation:
        mount = self._mount
        if mount is None:
            raise RuntimeError(
                f"{type(self).__name__} is not attached to a simulated world: build a uvservo.sim.World(robot, camera, scene) first"
            )
        self.last_pose = pose = mount.camera_pose()
        self.last_scene = scene = mount.scene
        return self.render(pose, scene)
