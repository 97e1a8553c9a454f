"""Tests of uvservo.math.kinematics: DH forward kinematics, Jacobian, inverse kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from uvservo.errors import UnreachableError
from uvservo.math.kinematics import (
    PUMA560_DH,
    PUMA560_JOINT_LIMITS_RAD,
    dh_transform,
    forward_kinematics,
    geometric_jacobian,
    interpolate_poses,
    inverse_kinematics,
    inverse_kinematics_path,
    link_frames,
    pose_residual,
)
from uvservo.math.transforms import make_transform

LIM = PUMA560_JOINT_LIMITS_RAD
MID = LIM.mean(axis=1)
HALF = (LIM[:, 1] - LIM[:, 0]) / 2
T_TOOL = make_transform(Rotation.from_euler("xyz", [5, -10, 45], degrees=True).as_matrix(), [0.01, -0.02, 0.06])
T_BASE = make_transform(Rotation.from_euler("xyz", [0, 0, 30], degrees=True).as_matrix(), [0.1, 0.2, 0.672])


def q_within(fraction: float):
    """Hypothesis strategy: joint vectors within ``fraction`` of each half-range about the middle."""
    return st.lists(
        st.floats(-fraction, fraction, allow_nan=False), min_size=6, max_size=6
    ).map(lambda u: MID + np.asarray(u) * HALF)


def slow_fk(dh, q, T_base=None, T_tool=None):
    """Independent forward kinematics: the textbook product of elementary transforms."""

    def rz(t):
        return make_transform(Rotation.from_euler("z", t).as_matrix())

    def rx(t):
        return make_transform(Rotation.from_euler("x", t).as_matrix())

    def tr(x, y, z):
        return make_transform(None, [x, y, z])

    T = np.eye(4) if T_base is None else T_base.copy()
    for (a, alpha, d, offset), qi in zip(dh, q):
        T = T @ rz(qi + offset) @ tr(0, 0, d) @ tr(a, 0, 0) @ rx(alpha)
    return T if T_tool is None else T @ T_tool


# ------------------------------------------------------------------ forward


def test_dh_transform_matches_elementary_product():
    a, alpha, d, theta = 0.3, 0.7, -0.2, 1.1
    expected = slow_fk(np.array([[a, alpha, d, 0.0]]), [theta])
    np.testing.assert_allclose(dh_transform(a, alpha, d, theta), expected, atol=1e-15)


def test_puma560_fk_at_zero_matches_robotics_toolbox():
    # p560.fkine(qz) in Corke's Robotics Toolbox: identity rotation, t = [0.4521, -0.1500, 0.4318]
    T = forward_kinematics(PUMA560_DH, np.zeros(6))
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], [0.4318 + 0.0203, -0.15005, 0.4318], atol=1e-15)


def test_puma560_fk_ready_pose_points_straight_up():
    # qr = [0, 90, -90, 0, 0, 0] deg: arm vertical, wrist centre at a2 + d4 above the shoulder
    T = forward_kinematics(PUMA560_DH, np.radians([0, 90, -90, 0, 0, 0]))
    np.testing.assert_allclose(T[:3, 3], [0.0203, -0.15005, 0.4318 + 0.4318], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(q_within(1.0))
def test_fk_matches_slow_implementation(q):
    np.testing.assert_allclose(
        forward_kinematics(PUMA560_DH, q, T_BASE, T_TOOL), slow_fk(PUMA560_DH, q, T_BASE, T_TOOL), atol=1e-12
    )
    frames = link_frames(PUMA560_DH, q, T_BASE)
    assert frames.shape == (7, 4, 4)
    np.testing.assert_allclose(frames[0], T_BASE, atol=1e-15)
    np.testing.assert_allclose(frames[-1] @ T_TOOL, forward_kinematics(PUMA560_DH, q, T_BASE, T_TOOL), atol=1e-12)


def test_fk_rejects_wrong_shapes():
    with pytest.raises(ValueError, match=r"q must have shape \(6,\), got shape \(5,\)"):
        forward_kinematics(PUMA560_DH, np.zeros(5))
    with pytest.raises(ValueError, match=r"dh must have shape \(n, 4\)"):
        forward_kinematics(PUMA560_DH[:, :3], np.zeros(6))


# ------------------------------------------------------------------ Jacobian


def numeric_jacobian(q, T_tool, T_base, h=1e-6):
    J = np.zeros((6, 6))
    R = forward_kinematics(PUMA560_DH, q, T_base, T_tool)[:3, :3]
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        Tp = forward_kinematics(PUMA560_DH, q + dq, T_base, T_tool)
        Tm = forward_kinematics(PUMA560_DH, q - dq, T_base, T_tool)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h) @ R.T  # skew(omega)
        J[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


@settings(max_examples=40, deadline=None)
@given(q_within(1.0), st.booleans())
def test_geometric_jacobian_matches_finite_differences(q, with_frames):
    T_tool, T_base = (T_TOOL, T_BASE) if with_frames else (None, None)
    J = geometric_jacobian(PUMA560_DH, q, T_tool, T_base)
    assert J.shape == (6, 6)
    np.testing.assert_allclose(J, numeric_jacobian(q, T_tool, T_base), atol=1e-6)


# ------------------------------------------------------------------ inverse


@settings(max_examples=25, deadline=None)
@given(q_within(0.8), st.lists(st.floats(-0.3, 0.3), min_size=6, max_size=6))
def test_ik_round_trip(q, perturbation):
    T = forward_kinematics(PUMA560_DH, q, T_tool=T_TOOL)
    seed = np.clip(q + np.asarray(perturbation), LIM[:, 0], LIM[:, 1])
    q_ik = inverse_kinematics(PUMA560_DH, T, seed, LIM, T_tool=T_TOOL)
    assert np.all(q_ik >= LIM[:, 0]) and np.all(q_ik <= LIM[:, 1])
    np.testing.assert_allclose(forward_kinematics(PUMA560_DH, q_ik, T_tool=T_TOOL), T, atol=1e-9)
    e = pose_residual(forward_kinematics(PUMA560_DH, q_ik, T_tool=T_TOOL), T)
    assert np.linalg.norm(e[:3]) <= 1e-10 and np.linalg.norm(e[3:]) <= 1e-10


def test_ik_from_a_distant_seed():
    q = np.radians([30, 60, -150, 40, -50, 120])
    T = forward_kinematics(PUMA560_DH, q)
    q_ik = inverse_kinematics(PUMA560_DH, T, MID, LIM)
    np.testing.assert_allclose(forward_kinematics(PUMA560_DH, q_ik), T, atol=1e-9)


def test_ik_follows_the_roll_direction_continuously():
    # a +170 deg roll about the last axis must end on q6 = +170 deg, not -190 deg
    q0 = np.radians([0, 45, -185, -20, -60, 0])
    T0 = forward_kinematics(PUMA560_DH, q0)
    q_ik = inverse_kinematics(PUMA560_DH, T0 @ make_transform(Rotation.from_euler("z", 170, degrees=True).as_matrix()), q0, LIM)
    np.testing.assert_allclose(q_ik, q0 + np.radians([0, 0, 0, 0, 0, 170]), atol=1e-8)
    q_ik = inverse_kinematics(PUMA560_DH, T0 @ make_transform(Rotation.from_euler("z", -170, degrees=True).as_matrix()), q0, LIM)
    np.testing.assert_allclose(q_ik, q0 - np.radians([0, 0, 0, 0, 0, 170]), atol=1e-8)


def test_ik_unreachable_pose_raises_with_residuals():
    T = make_transform(None, [2.0, 0.0, 0.0])  # the arm reaches about 0.9 m
    with pytest.raises(UnreachableError, match=r"position error of 1\.\d+ m and a rotation error of"):
        inverse_kinematics(PUMA560_DH, T, MID, LIM)


def test_ik_pose_outside_joint_limits_raises():
    # reachable with q1 = 170 deg, beyond joint 1's +-160 deg; the other q1 branch needs other joints out of range too
    limits = LIM.copy()
    limits[1:] = [[-0.2, 0.2]] * 5  # pin the other joints near zero
    T = forward_kinematics(PUMA560_DH, np.radians([170, 0, 0, 0, 0, 0]))
    with pytest.raises(UnreachableError, match="No joint solution within the joint limits"):
        inverse_kinematics(PUMA560_DH, T, np.zeros(6), limits)


def test_ik_rejects_bad_inputs():
    with pytest.raises(ValueError, match=r"T_target must have shape \(4, 4\)"):
        inverse_kinematics(PUMA560_DH, np.eye(3), MID, LIM)
    with pytest.raises(ValueError, match=r"joint_limits must have shape \(6, 2\)"):
        inverse_kinematics(PUMA560_DH, np.eye(4), MID, LIM[:5])
    with pytest.raises(ValueError, match="q_seed must be finite"):
        inverse_kinematics(PUMA560_DH, np.eye(4), np.full(6, np.nan), LIM)


def test_interpolate_poses_and_path():
    q0 = np.radians([0, 45, -185, -20, -60, 0])
    q1 = np.radians([10, 30, -180, -10, -45, 60])
    T0 = forward_kinematics(PUMA560_DH, q0)
    T1 = forward_kinematics(PUMA560_DH, q1)
    P = interpolate_poses(T0, T1, 11)
    assert P.shape == (11, 4, 4)
    np.testing.assert_allclose(P[0], T0)
    np.testing.assert_allclose(P[-1], T1)
    np.testing.assert_allclose(P[5, :3, 3], (T0[:3, 3] + T1[:3, 3]) / 2)
    Q = inverse_kinematics_path(PUMA560_DH, P, q0, LIM)
    assert Q.shape == (11, 6)
    np.testing.assert_allclose(Q[-1], q1, atol=1e-8)
    assert np.abs(np.diff(Q, axis=0)).max() < math.radians(10)
