"""Tests of the PUMA 560 robot component and of its default start / camera mount."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from uvservo.errors import ConfigError, JointLimitError, UnreachableError
from uvservo.interfaces import Robot
from uvservo.math.kinematics import (
    PUMA560_DH,
    PUMA560_JOINT_LIMITS_RAD,
    forward_kinematics,
    geometric_jacobian,
    interpolate_poses,
    inverse_kinematics_path,
)
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M, desired_camera_transform
from uvservo.math.transforms import make_transform, transform_points
from uvservo_plugins.robots.puma560 import Puma560Robot, Puma560RobotConfig

#: The paper's motions: (rotation_deg, translation_m, pivot)
MOTIONS = {
    "B": ((0, 0, 0), (0.054, 0.054, -0.054), "camera"),
    "C": ((0, 0, 0), (0, 0, 0.179), "camera"),
    "D": ((-35.2, -14.5, -12.8), (0.086, 0.086, -0.086), "target"),
    "E": ((0, 0, 85), (0, 0, 0.25), "camera"),
    "F": ((0, 0, 170), (0, 0, 0.5), "camera"),
}


@pytest.fixture
def robot():
    return Puma560Robot()


def desired_pose(robot, motion):
    rotation_deg, translation_m, pivot = MOTIONS[motion]
    T_cam0_camd = desired_camera_transform(rotation_deg, translation_m, pivot, DEFAULT_TARGET_POINTS_M)
    return robot.camera_pose() @ T_cam0_camd


def margins_deg(robot, q):
    lim = robot.joint_limits
    return np.degrees(np.minimum(q - lim[:, 0], lim[:, 1] - q))


def smallest_singular_value(robot, q):
    return np.linalg.svd(geometric_jacobian(PUMA560_DH, q, robot.T_flange_cam), compute_uv=False)[-1]


# ------------------------------------------------------------------ interface


def test_is_a_robot_with_copies(robot):
    assert isinstance(robot, Robot)
    assert robot.n_joints == 6
    np.testing.assert_allclose(robot.joint_limits, PUMA560_JOINT_LIMITS_RAD)
    np.testing.assert_allclose(robot.q, robot.q_start)
    q = robot.q
    q[0] = 1.0
    robot.joint_limits[0, 0] = 5.0
    np.testing.assert_allclose(robot.q, robot.q_start)
    np.testing.assert_allclose(robot.joint_limits, PUMA560_JOINT_LIMITS_RAD)


def test_camera_pose_is_fk_times_mount(robot):
    T_flange = forward_kinematics(PUMA560_DH, robot.q)
    np.testing.assert_allclose(robot.camera_pose(), T_flange @ robot.T_flange_cam, atol=1e-15)
    # the optical axis is joint 6's axis
    np.testing.assert_allclose(robot.camera_pose()[:3, 2], T_flange[:3, 2], atol=1e-15)


def test_roll_about_optical_axis_is_joint6(robot):
    T0 = robot.camera_pose()
    robot.apply_velocity(np.array([0, 0, 0, 0, 0, 1.0]), 0.5)
    expected = T0 @ make_transform(Rotation.from_euler("z", 0.5).as_matrix())
    np.testing.assert_allclose(robot.camera_pose(), expected, atol=1e-12)


def test_config_from_keywords_and_validation():
    r = Puma560Robot(camera_translation_m=(0, 0, 0.1), joint_limits_deg=[(-200, 200)] * 6)
    np.testing.assert_allclose(r.T_flange_cam[:3, 3], [0, 0, 0.1])
    np.testing.assert_allclose(r.joint_limits, np.radians([[-200, 200]] * 6))
    # the default start must lie within overridden limits too
    with pytest.raises(ConfigError, match=r"joint 3 is -185\.00 deg, outside its limits \[-170\.00, 170\.00\]"):
        Puma560Robot(joint_limits_deg=[(-170, 170)] * 6)
    with pytest.raises(ConfigError, match="q_start_rads"):
        Puma560Robot(q_start_rads=(0,) * 6)
    with pytest.raises(ConfigError, match=r"joint 5 is 120\.00 deg, outside its limits \[-100\.00, 100\.00\]"):
        Puma560Robot(q_start_rad=(0, 0.5, -2, 0, math.radians(120), 0))
    with pytest.raises(ConfigError, match="joint 2: expected finite lower < upper"):
        Puma560Robot(joint_limits_deg=[(-90, 90), (10, -10)] + [(-90, 90)] * 4)
    with pytest.raises(ConfigError, match="expected 6"):
        Puma560Robot(joint_limits_deg=[(-90, 90)] * 5)
    with pytest.raises(Exception):
        Puma560RobotConfig().q_start_rad = (0,) * 6  # frozen


# ------------------------------------------------------------------ motion


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-0.2, 0.2, allow_nan=False), min_size=6, max_size=6),
    st.floats(0.0, 1.0, allow_nan=False),
)
def test_apply_velocity_integrates_exactly(qdot, dt):
    robot = Puma560Robot()
    q0 = robot.q
    robot.apply_velocity(np.asarray(qdot), dt)
    np.testing.assert_array_equal(robot.q, q0 + np.asarray(qdot) * dt)


def test_joint_limit_violation_raises_and_does_not_move(robot):
    q0 = robot.q
    upper5 = robot.joint_limits[4, 1]
    qdot = np.zeros(6)
    qdot[4] = 1.0
    dt = (upper5 - q0[4]) + 0.01
    with pytest.raises(JointLimitError, match=r"joint 5 would reach 100\.573 deg, beyond its upper limit 100\.000 deg"):
        robot.apply_velocity(qdot, dt)
    np.testing.assert_array_equal(robot.q, q0)
    robot.apply_velocity(-qdot * 0.1, 1.0)  # still moves afterwards
    np.testing.assert_allclose(robot.q[4], q0[4] - 0.1)


def test_reaching_a_limit_exactly_is_allowed(robot):
    q = robot.q
    q[0] = robot.joint_limits[0, 0]
    robot.reset(q)
    np.testing.assert_array_equal(robot.q, q)
    with pytest.raises(JointLimitError, match="joint 1 .* lower limit -160"):
        robot.apply_velocity(np.array([-1e-3, 0, 0, 0, 0, 0]), 1.0)


@pytest.mark.parametrize(
    "qdot, message",
    [
        (np.zeros(5), r"qdot must have shape \(6,\), got shape \(5,\)"),
        (np.zeros((6, 1)), r"qdot must have shape \(6,\), got shape \(6, 1\)"),
        (np.array([0, 0, np.nan, 0, 0, 0]), r"qdot must be finite; joint\(s\) \[3\] are \[nan\]"),
        (np.array([0, 0, 0, 0, 0, np.inf]), r"qdot must be finite; joint\(s\) \[6\] are \[inf\]"),
        ("fast", r"qdot must be a numeric array of shape \(6,\)"),
    ],
)
def test_bad_velocity_raises_value_error(robot, qdot, message):
    q0 = robot.q
    with pytest.raises(ValueError, match=message):
        robot.apply_velocity(qdot, 0.1)
    np.testing.assert_array_equal(robot.q, q0)


@pytest.mark.parametrize("dt", [-0.1, float("nan"), float("inf")])
def test_bad_dt_raises_value_error(robot, dt):
    with pytest.raises(ValueError, match="dt must be finite and >= 0 seconds"):
        robot.apply_velocity(np.zeros(6), dt)


def test_stop_and_reset(robot):
    robot.stop()
    np.testing.assert_array_equal(robot.q, robot.q_start)
    q = np.radians([10, 50, -180, 0, -45, 30])
    robot.reset(q)
    np.testing.assert_array_equal(robot.q, q)
    with pytest.raises(ValueError, match=r"q must have shape \(6,\)"):
        robot.reset(np.zeros(7))
    with pytest.raises(JointLimitError, match="joint 3 would reach 90.000 deg, beyond its upper limit 45.000 deg"):
        robot.reset(np.radians([0, 0, 90, 0, 0, 0]))
    np.testing.assert_array_equal(robot.q, q)


def test_inverse_kinematics_round_trip(robot):
    q = np.radians([15, 55, -175, -30, -50, 100])
    robot.reset(q)
    T = robot.camera_pose()
    robot.reset(robot.q_start)
    q_ik = robot.inverse_kinematics(T, robot.q_start)
    robot.reset(q_ik)
    np.testing.assert_allclose(robot.camera_pose(), T, atol=1e-9)
    with pytest.raises(UnreachableError, match="position error"):
        robot.inverse_kinematics(make_transform(None, [3.0, 0, 0]), robot.q_start)
    with pytest.raises(ValueError, match=r"T_world_cam must have shape \(4, 4\)"):
        robot.inverse_kinematics(np.eye(3), robot.q_start)


# ------------------------------------------------------------------ default start


def test_start_looks_at_the_target(robot):
    q_start = robot.q_start
    assert margins_deg(robot, q_start).min() > 35
    assert smallest_singular_value(robot, q_start) > 0.2
    assert abs(math.degrees(q_start[4])) > 30  # wrist far from q5 = 0
    T0 = robot.camera_pose()
    assert T0[2, 2] < -0.8  # optical axis points down onto the table
    points_world = transform_points(T0, DEFAULT_TARGET_POINTS_M)
    # target clear of the arm: every point farther than 0.9 m from the shoulder
    assert np.linalg.norm(points_world, axis=1).min() > 0.9


@pytest.mark.parametrize("motion", sorted(MOTIONS))
def test_paper_motions_are_reachable_with_margin(robot, motion):
    T_desired = desired_pose(robot, motion)
    q_desired = robot.inverse_kinematics(T_desired, robot.q_start)
    robot.reset(q_desired)
    np.testing.assert_allclose(robot.camera_pose(), T_desired, atol=1e-9)
    assert margins_deg(robot, q_desired).min() > 30
    assert smallest_singular_value(robot, q_desired) > 0.14
    assert abs(math.degrees(q_desired[4])) > 25


@pytest.mark.parametrize("motion, q6_deg", [("E", 85.0), ("F", 170.0)])
def test_roll_motions_have_a_continuous_joint_path_within_limits(robot, motion, q6_deg):
    T_desired = desired_pose(robot, motion)
    path = inverse_kinematics_path(
        PUMA560_DH, interpolate_poses(robot.camera_pose(), T_desired, 41), robot.q_start,
        robot.joint_limits, T_tool=robot.T_flange_cam,
    )
    # steps of at most 170 / 40 deg of roll and 1.25 cm: a branch jump would be tens of degrees
    assert np.degrees(np.abs(np.diff(path, axis=0))).max() < 10
    assert min(margins_deg(robot, q).min() for q in path) > 30
    # joint 6 turns the way the camera rolls, by about the roll angle
    assert np.all(np.diff(path[:, 5]) > 0)
    assert abs(math.degrees(path[-1, 5]) - q6_deg) < 15
    np.testing.assert_allclose(path[-1], robot.inverse_kinematics(T_desired, robot.q_start), atol=1e-8)


def test_random_goals_are_mostly_reachable(robot):
    rng = np.random.default_rng(7)
    T0 = robot.camera_pose()
    reached = 0
    n = 20
    for _ in range(n):
        axis = np.r_[rng.normal(size=2), 0.0]
        tilt = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.radians(rng.uniform(0, 20)))
        R = (tilt * Rotation.from_euler("z", rng.uniform(-180, 180), degrees=True)).as_matrix()
        try:
            robot.inverse_kinematics(T0 @ make_transform(R, rng.uniform(-0.2, 0.2, 3)), robot.q_start)
            reached += 1
        except UnreachableError:
            pass
    assert reached >= 0.9 * n
