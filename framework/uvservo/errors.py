"""Exceptions raised by uvservo.

Every error says what was wrong and what was expected. Errors that a running
servo loop can meet carry the run ``status`` they end the run with.
"""

from __future__ import annotations

__all__ = [
    "UvservoError",
    "ConfigError",
    "RegistryError",
    "UnknownComponentError",
    "ServoFault",
    "DegenerateGeometryError",
    "LostFeaturesError",
    "SingularJacobianError",
    "UnreachableError",
    "JointLimitError",
    "ComponentFault",
    "SafetyLimitError",
    "DeclinedError",
    "StaleFramesError",
    "JointBoxError",
    "OutputError",
]


class UvservoError(Exception):
    """Base class of every error raised by uvservo."""


class ConfigError(UvservoError, ValueError):
    """A configuration or parameter is invalid.

    The message names the offending key path and what was expected.
    """


class RegistryError(UvservoError):
    """A component cannot be found, loaded or accepted by the registry."""


class UnknownComponentError(RegistryError, LookupError):
    """No component of that kind is registered under that name."""


class ServoFault(UvservoError):
    """A fault that stops a servo run; ``status`` is the run status it sets."""

    status: str = "degenerate_geometry"


class DegenerateGeometryError(ServoFault, ValueError):
    """The input does not determine the geometry (too few, duplicate,
    collinear or non-finite points, coincident cameras, ...)."""

    status = "degenerate_geometry"


class LostFeaturesError(ServoFault):
    """Points needed by a feature are missing from the current view."""

    status = "lost_features"


class SingularJacobianError(ServoFault):
    """A Jacobian estimate is singular or not finite where it must be used."""

    status = "degenerate_geometry"


class UnreachableError(ServoFault):
    """The robot cannot reach a requested pose."""

    status = "unreachable"


class JointLimitError(ServoFault):
    """A command would take the robot beyond its joint limits."""

    status = "joint_limit"


class ComponentFault(ServoFault):
    """A component returned what its interface does not allow (a command of
    the wrong length, a NaN feature); the run ends as ``component_error``.

    The message says which component returned what, and what was expected.
    """

    status = "component_error"


class SafetyLimitError(ServoFault):
    """A motion of the servo's own beyond ``run.max_exploration_amplitude_rad``; refused before the robot
    moves (:class:`uvservo.servo.limits.MotionLimits`)."""

    status = "safety_limit"


class DeclinedError(ServoFault):
    """The confirmation callback (or the person at ``--confirm``) declined a motion; the robot stays still
    (:class:`uvservo.servo.limits.Confirmation`)."""

    status = "declined"


class StaleFramesError(ServoFault):
    """No fresh frame within ``run.watchdog_s`` (:class:`uvservo.servo.limits.Watchdog`, and the wait for a
    frame captured after a motion); the robot is stopped."""

    status = "stale_frames"


class JointBoxError(JointLimitError):
    """A command would take a joint out of ``run.joint_box_rad``; refused before the robot moves
    (:class:`uvservo.servo.limits.MotionLimits`)."""

    status = "joint_limit"


class OutputError(UvservoError, OSError):
    """Results could not be written (a full disk, a file-size limit, a link in the way).

    ``reason`` says why; ``paths`` lists what could not be written. What
    could be written is kept.
    """

    def __init__(self, reason: str, paths: list[str] | tuple[str, ...] = ()):
        super().__init__(reason)
        self.reason = reason
        self.paths = list(paths)

    def __str__(self) -> str:
        return self.reason
