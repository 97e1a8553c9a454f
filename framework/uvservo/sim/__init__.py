"""The simulation: everything that is ground truth.

The world, the target points, the true camera poses, placing the robot
anywhere, IK, the scenario and the evaluation (pose errors, retreat, points
in view) live here. The simulation wraps the servo loop
(:mod:`uvservo.servo`) and never the other way round.
"""

from .evaluation import GroundTruth, RunRecord, max_retreat, path_length_m
from .interfaces import CameraMount, Scene, SimulatedCamera, SimulatedRobot
from .run import simulate
from .targets import ScenarioTarget, scenario_target
from .world import Goal, World

__all__ = [
    "Scene",
    "SimulatedRobot",
    "SimulatedCamera",
    "CameraMount",
    "World",
    "Goal",
    "GroundTruth",
    "RunRecord",
    "max_retreat",
    "path_length_m",
    "simulate",
    "ScenarioTarget",
    "scenario_target",
]
