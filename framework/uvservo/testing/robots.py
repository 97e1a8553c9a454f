"""Checks of robots: state, velocity integration, bad commands, every joint's limits; a simulated robot's pose and IK."""

from __future__ import annotations

import math

import numpy as np

from uvservo.errors import JointLimitError
from uvservo.sim import SimulatedRobot

from ._subject import build as _build
from ._subject import fail as _fail

__all__ = [
    "check_robot_state",
    "check_robot_velocity_integration",
    "check_robot_rejects_bad_command",
    "check_robot_joint_limits",
    "check_simulated_robot_pose_and_ik",
]


def _is_rigid(T) -> bool:
    T = np.asarray(T)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return False
    R = T[:3, :3]
    return np.allclose(R.T @ R, np.eye(3), atol=1e-8) and np.isclose(np.linalg.det(R), 1.0, atol=1e-8) and np.allclose(T[3], [0, 0, 0, 1])


def _robot_at_start(cls):
    """The robot built from defaults, placed at its start when simulated; and its q."""
    robot = _build(cls)
    if isinstance(robot, SimulatedRobot):
        robot.reset(robot.q_start)
    return robot, np.asarray(robot.q, float)


def check_robot_state(kind: str, cls) -> None:
    """Shapes of q and joint limits; q lies within the limits; q is a copy."""
    robot, q0 = _robot_at_start(cls)
    n = robot.n_joints
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        _fail(cls, f"n_joints must be a positive int, got {n!r}")
    lim = np.asarray(robot.joint_limits)
    if lim.shape != (n, 2) or not np.all(lim[:, 0] < lim[:, 1]):
        _fail(cls, f"joint_limits must be (n, 2) with lower < upper, got {lim!r}")
    if q0.shape != (n,) or np.any(q0 < lim[:, 0]) or np.any(q0 > lim[:, 1]):
        _fail(cls, f"q {q0} is not an (n,) vector inside the joint limits")
    q = robot.q
    q[...] += 1.0
    if not np.allclose(robot.q, q0):
        _fail(cls, ".q must return a copy: mutating it moved the robot")


def check_robot_velocity_integration(kind: str, cls) -> None:
    """``apply_velocity(qdot, dt)`` moves the joints by ``qdot * dt``; zero keeps them."""
    robot, q0 = _robot_at_start(cls)
    n = robot.n_joints
    qdot = 0.02 * np.linspace(-1.0, 1.0, n) + 0.01
    robot.apply_velocity(qdot, 0.5)
    moved = robot.q - q0
    if not np.allclose(moved, 0.5 * qdot, atol=1e-3 * np.abs(qdot).max()):
        _fail(cls, f"apply_velocity({qdot}, 0.5) moved the joints by {moved}, expected qdot * dt")
    before = robot.q
    robot.stop()
    if not np.allclose(robot.q, before, atol=1e-9):
        _fail(cls, "stop() moved the robot")


def _expect_refusal(cls, robot, q0: np.ndarray, qdot: np.ndarray, dt: float, error: type, what: str) -> None:
    """``apply_velocity(qdot, dt)`` raises ``error`` and leaves the robot at ``q0``."""
    try:
        robot.apply_velocity(qdot, dt)
    except error:
        pass
    else:
        _fail(cls, f"accepted {what}")
    if not np.allclose(robot.q, q0):
        _fail(cls, f"moved on {what}")


def check_robot_rejects_bad_command(kind: str, cls) -> None:
    """A NaN or mis-shaped command is a ValueError and does not move the robot."""
    robot, q0 = _robot_at_start(cls)
    n = robot.n_joints
    bad_nan = np.zeros(n)
    bad_nan[0] = np.nan
    for bad, what in ((bad_nan, "a NaN command"), (np.zeros(n + 1), f"a command of shape ({n + 1},)")):
        _expect_refusal(cls, robot, q0, bad, 0.1, ValueError, what)


def check_robot_joint_limits(kind: str, cls) -> None:
    """A step past any joint's lower or upper limit raises JointLimitError without moving the robot.

    Every joint is tried on both sides, from the start (an unlimited side is skipped).
    """
    robot, q0 = _robot_at_start(cls)
    lim = np.asarray(robot.joint_limits, dtype=float)
    for j in range(robot.n_joints):
        for side, k, beyond in (("upper", 1, 0.1), ("lower", 0, -0.1)):
            if not math.isfinite(lim[j, k]):
                continue
            qdot = np.zeros(robot.n_joints)
            qdot[j] = (lim[j, k] - q0[j]) + beyond
            what = f"a step of joint {j + 1} past its {side} limit {lim[j, k]:.6g} (expected JointLimitError)"
            _expect_refusal(cls, robot, q0, qdot, 1.0, JointLimitError, what)


def check_simulated_robot_pose_and_ik(kind: str, cls) -> None:
    """A simulated robot: the camera pose is a rigid transform that follows the joints; IK reaches it back."""
    robot, q0 = _robot_at_start(cls)
    T0 = robot.camera_pose()
    if not _is_rigid(T0):
        _fail(cls, f"camera_pose() is not a rigid transform: {T0}")
    rng = np.random.default_rng(0)
    q1 = q0 + rng.uniform(-0.05, 0.05, robot.n_joints)
    robot.reset(q1)
    T1 = robot.camera_pose()
    if np.allclose(T0, T1):
        _fail(cls, "camera_pose() does not change when the joints move")
    q_ik = robot.inverse_kinematics(T1, q0)
    robot.reset(q_ik)
    T2 = robot.camera_pose()
    if not np.allclose(T1, T2, atol=1e-6):
        _fail(cls, f"inverse_kinematics does not reach the pose it was given (error {np.abs(T1 - T2).max():.3g})")


