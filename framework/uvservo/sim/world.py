"""A simulated world: a robot, its camera and a target, with the ground truth of all three."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uvservo.config import ScenarioConfig
from uvservo.errors import ConfigError
from uvservo.interfaces import Camera, Robot
from uvservo.math.scenario import desired_camera_transform, target_points
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform, transform_points

from .interfaces import Scene, SimulatedCamera, SimulatedRobot
from .targets import ScenarioTarget, scenario_target

__all__ = ["World", "Goal"]


@dataclass(frozen=True)
class Goal:
    """A scenario made concrete: the desired camera pose and the joints that reach it.

    Eye-to-hand, the camera stands still (its start and desired poses are
    the same) and ``T_world_target_start`` / ``T_world_target_desired`` are
    the carried target's poses; eye-in-hand they are the target's one pose
    (a tag target's; None for markers).
    """

    T_world_cam_start: np.ndarray
    T_world_cam_desired: np.ndarray
    q_start: np.ndarray
    q_desired: np.ndarray
    T_world_target_start: np.ndarray | None = None
    T_world_target_desired: np.ndarray | None = None
    mount: str = "eye-in-hand"


#: the fixed camera of eye-to-hand looks back along the hand's z axis: x kept, y and z turned over
_LOOK_BACK = np.diag([1.0, -1.0, -1.0])


class _Carried:
    """A target held by the robot's hand at ``T_hand_target``: its scene follows the hand's true pose."""

    def __init__(self, target: ScenarioTarget, T_hand_target: np.ndarray):
        self.target, self.T_hand_target = target, T_hand_target
        self._key: bytes | None = None
        self._scene: Scene | None = None

    def pose(self, T_world_hand: np.ndarray) -> np.ndarray:
        return T_world_hand @ self.T_hand_target

    def scene(self, T_world_hand: np.ndarray) -> Scene:
        key = np.asarray(T_world_hand, dtype=float).tobytes()
        if key != self._key:  # a capture and the truth of one step read the same scene
            self._scene, self._key = self.target.scene(self.pose(T_world_hand)), key
        return self._scene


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
        self._scene = scene
        self._carried: _Carried | None = None
        self._T_world_cam_fixed: np.ndarray | None = None
        camera.attach(self)

    @property
    def scene(self) -> Scene | None:
        """What the camera sees now: the standing target, or the carried one where the hand holds it."""
        if self._carried is not None:
            return self._carried.scene(self.robot.camera_pose())
        return self._scene

    @scene.setter
    def scene(self, scene: Scene | None) -> None:
        """Stand ``scene`` in the world (eye-in-hand: the camera on the robot again)."""
        self._scene, self._carried, self._T_world_cam_fixed = scene, None, None

    @property
    def mount(self) -> str:
        """"eye-in-hand", or "eye-to-hand" once :meth:`set_scenario` has given the robot a target to carry."""
        return "eye-to-hand" if self._carried is not None else "eye-in-hand"

    @property
    def carried_target(self) -> ScenarioTarget | None:
        """The target the robot's hand holds (eye-to-hand), or None."""
        return None if self._carried is None else self._carried.target

    def camera_pose(self) -> np.ndarray:
        """``(4, 4)`` true pose of the camera (the robot's camera mount, or the fixed camera of eye-to-hand)."""
        if self._T_world_cam_fixed is not None:
            return self._T_world_cam_fixed.copy()
        return self.robot.camera_pose()

    def target_pose(self) -> np.ndarray | None:
        """``(4, 4)`` the carried target's true pose (eye-to-hand), the standing tag target's, or None."""
        if self._carried is not None:
            return self._carried.pose(self.robot.camera_pose())
        return None if self._scene is None else self._scene.T_world_target

    def place(self, q: np.ndarray) -> None:
        """Put the robot at joints ``q`` (the simulator's hand; a person's on hardware)."""
        self.robot.reset(q)

    def set_scenario(self, scenario: ScenarioConfig, scene: Scene | None = None) -> Goal:
        """Place the robot at its start and the target, and solve for the scenario's goal.

        Eye-in-hand, the target is ``scenario.points_m`` in the start camera's
        frame, or the scenario's tag target before it, unless ``scene`` is
        given. Eye-to-hand, see :meth:`_set_eye_to_hand`. Raises
        :class:`~uvservo.errors.UnreachableError` when IK finds no goal
        configuration within the joint limits.
        """
        robot = self.robot
        q_start = robot.q_start
        self.scene = None
        self.place(q_start)
        if scenario.mount == "eye-to-hand":
            return self._set_eye_to_hand(scenario, scene, q_start)
        T0 = self.camera_pose()
        if scene is None:
            if scenario.target == "markers":
                scene = Scene(transform_points(T0, target_points(scenario.points_m)))
            else:
                target = scenario_target(scenario)
                scene = target.scene(T0 @ target.T_cam0_target)
        self.scene = scene
        points_cam0 = transform_points(np.linalg.inv(T0), self.scene.points_world)
        T_cam0_camd = desired_camera_transform(scenario.rotation_deg, scenario.translation_m, scenario.pivot, points_cam0)
        T_world_camd = T0 @ T_cam0_camd
        q_desired = robot.inverse_kinematics(T_world_camd, q_start)
        T_target = scene.T_world_target
        return Goal(T0, T_world_camd, q_start, q_desired, T_target, T_target)

    def _set_eye_to_hand(self, scenario: ScenarioConfig, scene: Scene | None, q_start: np.ndarray) -> Goal:
        """Fix the camera, put the target in the robot's hand, and solve for the hand pose of the target's goal.

        The hand is the frame of the robot's camera mount (``camera_pose()``,
        whose ``inverse_kinematics`` solves for it). The target stands before
        the fixed camera as it would before the eye-in-hand camera at the
        start (``T_cam0_target``), and the hand holds it rigidly from there.
        The scenario's motion, in the camera frame, moves the target's points:
        ``p -> R p + t`` about the camera centre (``pivot = "camera"``), or
        ``p -> R (p - c) + c + t`` about their centroid ``c`` (``"target"``).
        """
        if scene is not None:
            raise ConfigError(
                "an eye-to-hand scenario builds its carried target from scenario.target; a scene given to "
                "set_scenario stands in the world: use mount = 'eye-in-hand' with it, or give no scene"
            )
        target = scenario_target(scenario)
        T_world_hand0 = self.robot.camera_pose()
        centroid_cam0 = transform_points(target.T_cam0_target, target.centroid[None, :])[0]
        if scenario.camera_pose_world is None:
            # the camera that sees the target as at the start of eye-in-hand, its centroid hand_offset_m ahead of the hand
            T_hand_cam = make_transform(_LOOK_BACK, np.array([0.0, 0.0, scenario.hand_offset_m]) - _LOOK_BACK @ centroid_cam0)
            T_world_cam = T_world_hand0 @ T_hand_cam
        else:
            position, angles = scenario.camera_pose_world
            T_world_cam = make_transform(euler_xyz_deg(angles), np.asarray(position, dtype=float))
        T_world_target0 = T_world_cam @ target.T_cam0_target
        T_hand_target = invert_transform(T_world_hand0) @ T_world_target0
        points_cam0 = transform_points(target.T_cam0_target, target.points)
        motion = desired_camera_transform(scenario.rotation_deg, scenario.translation_m, scenario.pivot, points_cam0)
        T_world_targetd = T_world_cam @ motion @ target.T_cam0_target
        T_world_handd = T_world_targetd @ invert_transform(T_hand_target)
        self._carried = _Carried(target, T_hand_target)
        self._T_world_cam_fixed = T_world_cam
        q_desired = self.robot.inverse_kinematics(T_world_handd, q_start)
        return Goal(T_world_cam, T_world_cam, q_start, q_desired, T_world_target0, T_world_targetd, "eye-to-hand")
