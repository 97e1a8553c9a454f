"""uvservo.math.urdf: a URDF's chain against PyBullet's own forward kinematics and against the DH model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from uvservo.math.dh import forward_kinematics, geometric_jacobian
from uvservo.math.kinematic_model import DHModel, KinematicModel
from uvservo.math.puma560 import PUMA560_DH, PUMA560_JOINT_LIMITS_RAD, puma560_model
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo.math.urdf import UrdfChain, chain_frames, point_jacobian, read_urdf, urdf_joints

pybullet = pytest.importorskip("pybullet")
pybullet_data = pytest.importorskip("pybullet_data")

ARMS = {"panda": ("franka_panda/panda.urdf", "panda_hand"), "iiwa": ("kuka_iiwa/model.urdf", None)}
CHAINS = {name: UrdfChain(urdf, ee_link=ee) for name, (urdf, ee) in ARMS.items()}
T_FLANGE_CAM = make_transform(euler_xyz_deg((0.0, 0.0, 45.0)), (0.0, 0.0, 0.06))


@pytest.fixture(scope="module")
def bullet():
    """A private PyBullet server with both arms loaded; ``(client, {arm: (body, joint index, link index)})``."""
    client = pybullet.connect(pybullet.DIRECT)
    bodies = {}
    for name, (urdf, _) in ARMS.items():
        body = pybullet.loadURDF(
            f"{pybullet_data.getDataPath()}/{urdf}", useFixedBase=True, physicsClientId=client
        )
        infos = [pybullet.getJointInfo(body, i, physicsClientId=client) for i in range(pybullet.getNumJoints(body, physicsClientId=client))]
        bodies[name] = (body, {i[1].decode(): i[0] for i in infos}, {i[12].decode(): i[0] for i in infos}, infos)
    yield client, bodies
    pybullet.disconnect(client)


def fractions(n):
    return st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n).map(np.array)


def within(chain, u):
    lo, hi = np.clip(chain.joint_limits, -math.pi, math.pi).T
    return lo + u * (hi - lo)


def bullet_pose(client, body, link):
    state = pybullet.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return make_transform(np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3), state[4])


@pytest.mark.parametrize("arm", sorted(ARMS))
@settings(max_examples=30, deadline=None, derandomize=True)
@given(u=fractions(7))
def test_chain_is_pybullets_forward_kinematics(bullet, arm, u):
    client, bodies = bullet
    chain = CHAINS[arm]
    body, joints, links, _ = bodies[arm]
    q = within(chain, u)
    for name, value in zip(chain.joint_names, q):
        pybullet.resetJointState(body, joints[name], float(value), physicsClientId=client)
    # PyBullet's base link frame is its world origin with a fixed base (single precision in its link states)
    np.testing.assert_allclose(chain.T_base_flange(q), bullet_pose(client, body, links[chain.ee_link]), atol=2e-6)


@pytest.mark.parametrize("arm", sorted(ARMS))
def test_the_chain_has_the_arms_seven_joints_and_pybullets_limits(bullet, arm):
    _, bodies = bullet
    chain = CHAINS[arm]
    assert chain.n_joints == 7 and isinstance(chain, KinematicModel)
    infos = {i[1].decode(): i for i in bodies[arm][3]}
    expected = [(infos[n][8], infos[n][9]) for n in chain.joint_names]
    np.testing.assert_allclose(chain.joint_limits, expected, rtol=1e-12)


def twist(T_a, T_b, h):
    """Linear and angular velocity ``(6,)``, base frame, of a frame moving from ``T_a`` to ``T_b`` in time ``h``."""
    return np.concatenate([T_b[:3, 3] - T_a[:3, 3], Rotation.from_matrix(T_b[:3, :3] @ T_a[:3, :3].T).as_rotvec()]) / h


@pytest.mark.parametrize("arm", sorted(ARMS))
@settings(max_examples=15, deadline=None, derandomize=True)
@given(u=fractions(7))
def test_jacobian_is_the_derivative_of_the_pose(arm, u):
    chain = CHAINS[arm]
    q = within(chain, 0.05 + 0.9 * u)
    J = chain.jacobian(q)
    h = 1e-6
    for k in range(chain.n_joints):
        dq = np.zeros(chain.n_joints)
        dq[k] = h
        np.testing.assert_allclose(twist(chain.T_base_flange(q - dq), chain.T_base_flange(q + dq), 2 * h), J[:, k], atol=1e-7)
    # the flange Jacobian is the same twist in the flange frame
    R = chain.T_base_flange(q)[:3, :3]
    np.testing.assert_allclose(chain.flange_jacobian(q), np.vstack([R.T @ J[:3], R.T @ J[3:]]), atol=1e-15)


# ------------------------------------------------------------------ the PUMA 560's URDF against its DH model


def puma_urdf():
    from uvservo_plugins._pybullet_world import dh_urdf

    return dh_urdf(np.array(PUMA560_DH), np.array(PUMA560_JOINT_LIMITS_RAD), T_FLANGE_CAM)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(u=fractions(6))
def test_the_pumas_generated_urdf_is_its_dh_model(u):
    flange, camera = UrdfChain(puma_urdf(), "base", "link6"), UrdfChain(puma_urdf(), "base", "camera")
    model = puma560_model()
    q = within(model, u)
    np.testing.assert_allclose(flange.T_base_flange(q), model.T_base_flange(q), atol=1e-11)
    np.testing.assert_allclose(camera.T_base_flange(q), forward_kinematics(PUMA560_DH, q, T_tool=T_FLANGE_CAM), atol=1e-11)
    np.testing.assert_allclose(flange.jacobian(q), model.jacobian(q), atol=1e-11)
    np.testing.assert_allclose(camera.jacobian(q), geometric_jacobian(PUMA560_DH, q, T_tool=T_FLANGE_CAM), atol=1e-11)
    np.testing.assert_allclose(flange.joint_limits, PUMA560_JOINT_LIMITS_RAD, atol=1e-11)


def test_the_dh_model_is_the_dh_functions_to_the_last_bit():
    model = puma560_model()
    q = np.radians([10.0, 50.0, -170.0, -25.0, -55.0, 30.0])
    np.testing.assert_array_equal(model.T_base_flange(q), forward_kinematics(PUMA560_DH, q))
    np.testing.assert_array_equal(model.jacobian(q), geometric_jacobian(PUMA560_DH, q))
    assert model.n_joints == 6 and model.name == "puma560"
    np.testing.assert_array_equal(model.joint_limits, PUMA560_JOINT_LIMITS_RAD)
    assert np.all(np.isinf(DHModel(PUMA560_DH).joint_limits))


# ------------------------------------------------------------------ joint types and errors

SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="world"/><link name="carriage"/><link name="arm"/><link name="tip"/>
  <joint name="slide" type="prismatic"><parent link="world"/><child link="carriage"/>
    <origin xyz="0.1 0 0.2" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
  <joint name="spin" type="continuous"><parent link="carriage"/><child link="arm"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 2"/></joint>
  <joint name="mount" type="fixed"><parent link="arm"/><child link="tip"/><origin xyz="0.4 0 0"/></joint>
</robot>
"""


def test_prismatic_continuous_and_fixed_joints():
    chain = UrdfChain(SLIDER)
    assert (chain.base_link, chain.ee_link, chain.joint_names) == ("world", "tip", ["slide", "spin"])
    np.testing.assert_array_equal(chain.joint_limits, [[-0.5, 0.5], [-np.inf, np.inf]])
    T = chain.T_base_flange(np.array([0.25, math.pi / 2]))
    # the carriage slides along its x, which the origin's yaw turns to the base's y; the arm then points along -x
    np.testing.assert_allclose(T[:3, 3], [0.1 - 0.4, 0.25, 0.5], atol=1e-12)
    J = chain.jacobian(np.array([0.25, math.pi / 2]))
    np.testing.assert_allclose(J[:, 0], [0, 1, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(J[:, 1], [0, -0.4, 0, 0, 0, 1], atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"urdf": "franka_panda/panda.urdf"}, ["branches", "panda_leftfinger", "panda_rightfinger", "ee_link"]),
        ({"urdf": "kuka_iiwa/model.urdf", "ee_link": "hand"}, ["ee_link 'hand' is not a link", "lbr_iiwa_link_7"]),
        ({"urdf": SLIDER, "base_link": "arm", "ee_link": "carriage"}, ["'arm' is not above ee_link 'carriage'"]),
        ({"urdf": SLIDER, "base_link": "arm", "ee_link": "tip"}, ["no moving joint"]),
        ({"urdf": SLIDER.replace("continuous", "planar")}, ["'spin'", "'planar'"]),
        ({"urdf": "<robot name='x'><joint name='j' type='fixed'><parent link='a'/></joint></robot>"}, ["'j'", "child"]),
        ({"urdf": "<robot><link"}, ["not well-formed"]),
    ],
)
def test_a_chain_that_cannot_be_built_is_named(kwargs, words):
    with pytest.raises(ValueError) as err:
        UrdfChain(**kwargs)
    for word in words:
        assert word in str(err.value)


def test_joints_named_in_a_transmission_are_not_the_robots_and_limits_are_read_as_written():
    urdf = SLIDER.replace(
        "</robot>",
        "<transmission name='t'><joint name='slide'><hardwareInterface>x</hardwareInterface></joint></transmission>"
        "</robot>",
    )
    assert [j.name for j in urdf_joints(urdf)] == ["slide", "spin", "mount"]
    joints = {j.name: j for j in urdf_joints(urdf)}
    slide, spin = joints["slide"], joints["spin"]
    assert (slide.lower, slide.upper, slide.limits) == (-0.5, 0.5, (-0.5, 0.5))
    assert math.isnan(spin.lower) and spin.limits == (-math.inf, math.inf) and spin.movable
    np.testing.assert_array_equal(slide.motion(0.25)[:3, 3], 0.25 * slide.axis)
    with pytest.raises(ValueError, match="limit velocity is 'fast', expected a number"):
        urdf_joints(SLIDER.replace('velocity="1"', 'velocity="fast"'))


def test_chain_frames_from_a_start_pose_is_that_pose_times_the_chain():
    chain = CHAINS["iiwa"]
    q = np.radians([10.0, -20.0, 30.0, -40.0, 50.0, -60.0, 70.0])
    T_start = make_transform(euler_xyz_deg((5.0, 10.0, -15.0)), (0.1, -0.2, 0.3))
    T, axes = chain_frames(chain.path, q, T_start)
    np.testing.assert_allclose(T, T_start @ chain.T_base_flange(q), atol=1e-12)
    np.testing.assert_array_equal(point_jacobian(axes, T[:3, 3], 8, [1, 0, 2, 3, 4, 5, -1])[:, [6, 7]], 0.0)


def test_a_loop_of_joints_is_an_error_not_a_hang():
    loop = (
        "<robot name='loop'><joint name='a' type='revolute'><parent link='x'/><child link='y'/>"
        "<limit lower='-1' upper='1'/></joint><joint name='b' type='revolute'><parent link='y'/><child link='x'/>"
        "<limit lower='-1' upper='1'/></joint><joint name='c' type='fixed'><parent link='w'/><child link='z'/></joint>"
        "</robot>"
    )
    with pytest.raises(ValueError, match="is not above"):
        UrdfChain(loop, base_link="w", ee_link="x")


def test_a_missing_urdf_names_where_it_was_looked_for(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no_arm\.urdf.*pybullet_data.*franka_panda/panda\.urdf"):
        read_urdf("no_arm.urdf")
    path = tmp_path / "slider.urdf"
    path.write_text(SLIDER)
    assert UrdfChain(path).joint_names == UrdfChain(str(path)).joint_names == ["slide", "spin"]


def test_a_wrong_q_is_a_value_error():
    with pytest.raises(ValueError, match=r"finite \(7,\) vector"):
        CHAINS["panda"].T_base_flange(np.zeros(6))
    with pytest.raises(ValueError, match=r"finite \(7,\) vector"):
        CHAINS["iiwa"].jacobian(np.full(7, np.nan))


def test_the_base_frame_is_base_links():
    """A chain from a link further up is the rest of the chain, seen from that link."""
    chain = CHAINS["iiwa"]
    upper = UrdfChain("kuka_iiwa/model.urdf", base_link="lbr_iiwa_link_2")
    q = np.radians([10.0, -20.0, 30.0, -40.0, 50.0, -60.0, 70.0])
    first_two = UrdfChain("kuka_iiwa/model.urdf", ee_link="lbr_iiwa_link_2").T_base_flange(q[:2])
    np.testing.assert_allclose(invert_transform(first_two) @ chain.T_base_flange(q), upper.T_base_flange(q[2:]), atol=1e-12)
