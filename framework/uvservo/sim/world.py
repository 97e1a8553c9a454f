"""A simulated world: a robot, its camera and a target, with the ground truth of all three."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uvservo.config import ScenarioConfig
from uvservo.errors import ConfigError
from uvservo.interfaces import Camera, Robot
from uvservo.math.scenario import desired_camera_transform, target_points
from uvservo.math.transforms import transform_points

from .interfaces import Scene, SimulatedCamera, SimulatedRobot

__all__ = ["World", "Goal"]


@dataclass(frozen=True)
class Goal:
    """A scenario made concrete: the desired camera pose and the joints that reach it."""

    T_world_cam_start: np.ndarray
    T_world_cam_desired: np.ndarray
    q_start: np.ndarray
    q_desired: np.ndarray


class World:
    """The robot, its camera and the scene; the camera is attached to it.

    Parameters
    ----------
    robot : Robot and SimulatedRobot
    camera : Camera and SimulatedCamera
    scene : Scene, optional
        The target; :meth:`set_scenario` places one from a scenario.
    """

    def __init__(self, robot: Robot, camera: Camera, scene: Scene | None = None):
        if not isinstance(robot, SimulatedRobot):
            raise ConfigError(
                f"a simulated run needs a simulated robot (uvservo.sim.SimulatedRobot); {type(robot).__name__} is not one"
            )
        if not isinstance(camera, SimulatedCamera):
            raise ConfigError(
                f"a simulated run needs a simulated camera (uvservo.sim.SimulatedCamera); {type(camera).__name__} is not one"
            )
        self.robot, self.camera = robot, camera
        self.scene = scene
        camera.attach(self)

    def camera_pose(self) -> np.ndarray:
        """``(4, 4)`` true pose of the camera."""
        return self.robot.camera_pose()

    def place(self, q: np.ndarray) -> None:
        """Put the robot at joints ``q`` (the simulator's hand; a person's on hardware)."""
        self.robot.reset(q)

    def set_scenario(self, scenario: ScenarioConfig, scene: Scene | None = None) -> Goal:
        """Place the robot at its start and the target, and solve for the scenario's goal.

        The target is ``scenario.points_m`` in the start camera's frame unless
        ``scene`` is given. Raises :class:`~uvservo.errors.UnreachableError`
        when IK finds no goal configuration within the joint limits.
        """
        robot = self.robot
        q_start = robot.q_start
        self.place(q_start)
        T0 = self.camera_pose()
        self.scene = scene if scene is not None else Scene(transform_points(T0, target_points(scenario.points_m)))
        points_cam0 = transform_points(np.linalg.inv(T0), self.scene.points_world)
        T_cam0_camd = desired_camera_transform(scenario.rotation_deg, scenario.translation_m, scenario.pivot, points_cam0)
        T_world_camd = T0 @ T_cam0_camd
        q_desired = robot.inverse_kinematics(T_world_camd, q_start)
        return Goal(T0, T_world_camd, q_start, q_desired)
