"""The servo loop, made of small parts that each can be replaced or tested alone.

- :class:`Sensing`: camera capture, extraction, the point order;
- :class:`Explorer`: exploratory motions (paper eq. 7-8, through
  :func:`uvservo.estimation.exploratory_jacobian`) and teaching views, by
  velocity commands;
- :func:`goal_schedule`: straight to the goal, or along an image path;
- :class:`StopRules`: converged, diverged, out of iterations;
- :class:`~uvservo.record.ServoRecord`: what the loop saw;
- :class:`Progress`: a status line on a terminal;
- :class:`Servo`: teaching by showing and the loop over them.

Nothing here imports :mod:`uvservo.sim`: the loop sees the six components
through the interfaces real hardware implements.
"""

from uvservo.record import ServoRecord

from .exploration import Explorer
from .loop import ROLES, Servo, StartView, Teaching, guarded, safe_stop
from .progress import Progress
from .schedule import FixedGoal, PathGoal, goal_schedule
from .sensing import Sensing
from .stopping import StopRules

__all__ = [
    "Servo",
    "Teaching",
    "StartView",
    "ROLES",
    "guarded",
    "safe_stop",
    "Sensing",
    "Explorer",
    "FixedGoal",
    "PathGoal",
    "goal_schedule",
    "StopRules",
    "Progress",
    "ServoRecord",
]
