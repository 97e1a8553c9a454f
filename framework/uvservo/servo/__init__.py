"""The servo loop, made of small parts that each can be replaced or tested alone.

- :class:`Sensing`: camera capture, extraction, the point order;
- :class:`Explorer`: exploratory motions (paper eq. 7-8, through
  :func:`uvservo.estimation.exploratory_jacobian`) and teaching views, by
  velocity commands;
- :func:`goal_schedule`: straight to the goal, or along an image path;
- :class:`StopRules`: converged, diverged, out of iterations;
- :class:`ExplorationPolicy`: when the loop re-measures the Jacobian, and
  how many times it may;
- :class:`GoalJacobianBlend`: near the goal the law leans on ``J_desired``;
- :class:`Ending`: where a run ends (where it stands, or at the mean pose);
- :func:`guarded`, :func:`safe_stop`: the fault path; the robot always stops;
- :class:`~uvservo.record.ServoRecord`: what the loop saw;
- :class:`Progress`: a status line on a terminal;
- :class:`Servo`: teaching by showing and the loop over them.

Nothing here imports :mod:`uvservo.sim`: the loop sees the six components
through the interfaces real hardware implements.
"""

from uvservo.errors import ComponentFault
from uvservo.record import ServoRecord

from .blend import GoalJacobianBlend, goal_jacobian_blend
from .ending import Ending, MeanPoseEnding, ending_for
from .exploration import Explorer
from .loop import Servo, StartView, Teaching
from .progress import Progress
from .safety import guarded, safe_stop
from .schedule import FixedGoal, PathGoal, goal_schedule
from .sensing import Sensing
from .stopping import StopRules
from .triggers import ExplorationPolicy, NeverExplore, exploration_policy

__all__ = [
    "Servo",
    "Teaching",
    "StartView",
    "guarded",
    "safe_stop",
    "ComponentFault",
    "Sensing",
    "Explorer",
    "FixedGoal",
    "PathGoal",
    "goal_schedule",
    "StopRules",
    "ExplorationPolicy",
    "NeverExplore",
    "exploration_policy",
    "GoalJacobianBlend",
    "goal_jacobian_blend",
    "Ending",
    "MeanPoseEnding",
    "ending_for",
    "Progress",
    "ServoRecord",
]
