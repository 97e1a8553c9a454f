"""The pybullet-urdf robot: the URDF's kinematics and limits, IK to 1e-9, conformance, and a 7-joint Panda servo run."""

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uvservo
from uvservo import Pipeline
from uvservo.errors import ConfigError, JointLimitError, UnreachableError
from uvservo.math.transforms import euler_xyz_deg, make_transform
from uvservo.testing import check_component
from uvservo_plugins.robots.pybullet_urdf import IK_TOLERANCE, PybulletUrdfRobot, resolve_urdf

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "configs" / "panda_markers.toml"
PANDA, KUKA, XARM = "franka_panda/panda.urdf", "kuka_iiwa/model.urdf", "xarm/xarm6_robot.urdf"

_robots: dict = {}


def robot(urdf: str, **params) -> PybulletUrdfRobot:
    """One robot per URDF and parameters, placed at its start (the shared world holds one robot at a time)."""
    key = (urdf, tuple(sorted(params.items())))
    r = _robots.get(key)
    if r is None or r._world.robot_id != r._body or r._world._robot_key != r._layout.urdf_text():
        _robots.clear()
        r = _robots[key] = PybulletUrdfRobot(urdf=urdf, **params)
    r.reset(r.q_start)
    return r


def random_q(r: PybulletUrdfRobot, rng: np.random.Generator, spread: float = 1.0) -> np.ndarray:
    lo, hi = r.joint_limits.T
    lo, hi = np.maximum(lo, -math.pi), np.minimum(hi, math.pi)
    q = r.q_start + rng.uniform(-spread, spread, r.n_joints)
    return np.clip(q, lo + 1e-3, hi - 1e-3)


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """Position (m) and rotation (rad, from the rotation vector, exact near zero) between two poses."""
    from scipy.spatial.transform import Rotation

    return (
        float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])),
        float(np.linalg.norm(Rotation.from_matrix(T_a[:3, :3].T @ T_b[:3, :3]).as_rotvec())),
    )


# ------------------------------------------------------------ kinematics and limits


@pytest.mark.parametrize("urdf", [PANDA, KUKA, XARM])
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_forward_kinematics_matches_pybullets_link_state(urdf, seed):
    r = robot(urdf, camera_translation_m=(0.03, -0.02, 0.08), camera_rotation_deg=(10.0, -20.0, 45.0))
    q = random_q(r, np.random.default_rng(seed), spread=2.0)
    r.reset(q)
    # PyBullet keeps link poses in single precision
    assert np.abs(r.camera_pose() - r.arm.camera_pose(q)).max() < 1e-6
    assert np.abs(r.ee_pose() @ r.T_ee_cam - r.camera_pose()).max() < 1e-6


@pytest.mark.parametrize("urdf", [PANDA, KUKA, XARM])
def test_forward_kinematics_matches_the_kinematic_model_of_the_urdf(urdf):
    """The same chain as uvservo.math.urdf.UrdfChain, the model a calibrated baseline reads."""
    from uvservo.math.urdf import UrdfChain

    r = robot(urdf)
    chain = UrdfChain(urdf, ee_link=r._layout.ee_link)
    assert chain.joint_names == list(r.joint_names)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = random_q(r, rng)
        assert np.abs(chain.T_base_flange(q) @ r.T_ee_cam - r.arm.camera_pose(q)).max() < 1e-12


def test_the_base_pose_moves_the_whole_arm():
    base = make_transform(euler_xyz_deg([0.0, 0.0, 30.0]), [0.2, -0.1, 0.3])
    moved = PybulletUrdfRobot(urdf=KUKA, base_translation_m=(0.2, -0.1, 0.3), base_rotation_deg=(0.0, 0.0, 30.0))
    T_moved = moved.camera_pose()
    at_origin = robot(KUKA)
    assert np.abs(base @ at_origin.camera_pose() - T_moved).max() < 1e-6


def _urdf_limits(urdf: str, names) -> tuple[np.ndarray, np.ndarray]:
    root = ET.parse(resolve_urdf(urdf)).getroot()
    by_name = {j.get("name"): j.find("limit") for j in root.findall("joint")}
    lim = np.array([[float(by_name[n].get("lower")), float(by_name[n].get("upper"))] for n in names])
    vel = np.array([float(by_name[n].get("velocity")) for n in names])
    return lim, vel


@pytest.mark.parametrize("urdf, n", [(PANDA, 7), (KUKA, 7), (XARM, 6)])
def test_joint_limits_are_the_urdfs(urdf, n):
    r = robot(urdf)
    assert r.n_joints == n and r.q.shape == (n,)
    lim, vel = _urdf_limits(urdf, r.joint_names)
    assert np.array_equal(r.joint_limits, lim)
    assert np.array_equal(r.velocity_limits, vel)
    # and PyBullet loaded the same
    p = r._p
    for k, j in enumerate(r._joints):
        info = p.getJointInfo(r._body, j, physicsClientId=r._client)
        assert info[1].decode() == r.joint_names[k]
        assert (info[8], info[9]) == tuple(lim[k])


def test_panda_default_drives_the_arm_and_keeps_the_fingers_fixed():
    r = robot(PANDA)
    assert r.joint_names == tuple(f"panda_joint{k}" for k in range(1, 8))
    every = PybulletUrdfRobot(urdf=PANDA, ee_link="panda_leftfinger", q_start_rad=tuple(robot(PANDA).q_start) + (0.01,))
    assert every.joint_names[-1] == "panda_finger_joint1" and every.n_joints == 8


def test_a_continuous_joint_gets_the_wide_limit_and_an_unknown_urdf_needs_a_start(tmp_path):
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<?xml version="1.0"?><robot name="two">'
        '<link name="base"/><link name="upper"/><link name="tool"/>'
        '<joint name="shoulder" type="continuous"><parent link="base"/><child link="upper"/>'
        '<axis xyz="0 0 1"/></joint>'
        '<joint name="elbow" type="revolute"><parent link="upper"/><child link="tool"/>'
        '<origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>'
        '<limit lower="-1.5" upper="1.5" effort="10" velocity="1"/></joint></robot>'
    )
    with pytest.raises(ConfigError, match="q_start_rad is required"):
        PybulletUrdfRobot(urdf=str(urdf))
    r = PybulletUrdfRobot(urdf=str(urdf), q_start_rad=(0.1, 0.2), continuous_limit_rad=4.0)
    assert r.joint_names == ("shoulder", "elbow")  # every movable joint, in URDF order; the tool the last link
    assert np.array_equal(r.joint_limits, [[-4.0, 4.0], [-1.5, 1.5]])
    assert np.array_equal(r.velocity_limits, [np.inf, 1.0])


def test_clear_errors_for_a_missing_urdf_and_unknown_names():
    with pytest.raises(ConfigError) as err:
        PybulletUrdfRobot(urdf="no_such_arm/arm.urdf")
    import pybullet_data

    assert "no_such_arm/arm.urdf" in str(err.value) and pybullet_data.getDataPath() in str(err.value)
    with pytest.raises(ConfigError, match="'panda_joint9' is not a joint"):
        PybulletUrdfRobot(urdf=PANDA, joints=("panda_joint1", "panda_joint9"))
    with pytest.raises(ConfigError, match="is not a link"):
        PybulletUrdfRobot(urdf=PANDA, ee_link="gripper")
    with pytest.raises(ConfigError, match="expected 7 finite values"):
        PybulletUrdfRobot(urdf=PANDA, q_start_rad=(0.0,) * 6)
    with pytest.raises(ConfigError, match="outside its limits"):
        PybulletUrdfRobot(urdf=PANDA, q_start_rad=(0.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0))


# ------------------------------------------------------------ commands


def test_a_command_of_the_wrong_length_or_too_fast_is_refused():
    r = robot(PANDA)
    q0 = r.q
    with pytest.raises(ValueError, match=r"shape \(7,\) \(one value per joint of \['panda_joint1', "):
        r.apply_velocity(np.zeros(6), 1.0)
    with pytest.raises(ValueError, match=r"finite; joint\(s\) \['panda_joint3'\] are \[nan\]"):
        r.apply_velocity(np.array([0, 0, np.nan, 0, 0, 0, 0]), 1.0)
    with pytest.raises(JointLimitError, match=r"apply_velocity: joint 4 \(panda_joint4\) would reach .* deg, beyond"):
        r.apply_velocity(np.array([0, 0, 0, 10.0, 0, 0, 0]), 1.0)
    with pytest.raises(ValueError, match="dt must be finite and >= 0"):
        r.apply_velocity(np.zeros(7), -0.1)
    fast = np.zeros(7)
    fast[6] = 2.7  # the URDF's 2.61 rad/s for panda_joint7
    with pytest.raises(JointLimitError, match="velocity limit 2.61"):
        r.apply_velocity(fast, 0.01)
    assert np.array_equal(r.q, q0)
    PybulletUrdfRobot(urdf=PANDA, enforce_velocity_limits=False).apply_velocity(fast, 0.01)


@pytest.mark.parametrize("urdf", [PANDA, XARM])
def test_dynamic_mode_tracks_the_commanded_velocity(urdf):
    r = robot(urdf, mode="dynamic")
    qdot = 0.05 * np.sin(np.arange(1, r.n_joints + 1))
    r.apply_velocity(qdot, 0.5)
    assert np.allclose(r.q - r.q_start, 0.5 * qdot, atol=2e-3)
    # the state PyBullet holds is the one reported
    assert np.abs(r.camera_pose() - r.arm.camera_pose(r.q)).max() < 1e-6


@pytest.mark.parametrize("urdf", [PANDA, KUKA, XARM])
def test_conformance(urdf):
    check_component("robots", (PybulletUrdfRobot, {"urdf": urdf}))


def test_registered_under_its_name():
    assert isinstance(uvservo.make("robots", "pybullet-urdf"), PybulletUrdfRobot)


# ------------------------------------------------------------ inverse kinematics


@pytest.mark.parametrize("urdf", [PANDA, KUKA])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ik_round_trip(urdf, seed):
    r = robot(urdf)
    rng = np.random.default_rng(seed)
    q_goal = random_q(r, rng, spread=0.6)
    T_goal = r.arm.camera_pose(q_goal)
    q = r.inverse_kinematics(T_goal, r.q_start)
    lo, hi = r.joint_limits.T
    assert np.all(q >= lo) and np.all(q <= hi)
    ep, er = pose_error(r.arm.camera_pose(q), T_goal)
    assert ep < IK_TOLERANCE and er < IK_TOLERANCE
    # the robot itself was not moved by the solve
    assert np.array_equal(r.q, r.q_start)
    r.reset(q)
    assert pose_error(r.camera_pose(), T_goal)[0] < 1e-6


@pytest.mark.parametrize("urdf", [PANDA, KUKA])
def test_a_redundant_arms_ik_stays_near_the_start(urdf):
    """On the self-motion manifold of the goal, the solution is where the start is closest: the start's offset
    has no component left in the null space, and no other solution nearby is nearer."""
    r = robot(urdf)
    T0 = r.camera_pose()
    T_goal = T0 @ make_transform(euler_xyz_deg([0.0, 0.0, 170.0]), [0.0, 0.0, 0.5])  # the paper's motion F
    q = r.inverse_kinematics(T_goal, r.q_start)
    assert max(pose_error(r.arm.camera_pose(q), T_goal)) < IK_TOLERANCE
    J = r.jacobian(q)
    null = np.eye(7) - np.linalg.pinv(J) @ J
    assert np.linalg.norm(null @ (r.q_start - q)) < 1e-4 * np.linalg.norm(r.q_start - q)


def test_ik_of_a_pose_out_of_reach_is_unreachable():
    r = robot(PANDA)
    T = r.camera_pose()
    T[:3, 3] += [2.0, 0.0, 0.0]
    with pytest.raises(UnreachableError, match="nearest found is"):
        r.inverse_kinematics(T, r.q_start)
    assert np.array_equal(r.q, r.q_start)


# ------------------------------------------------------------ servoing


def test_panda_servos_motion_f_on_the_marker_target_with_seven_joints():
    """examples/configs/panda_markers.toml: the kinematic Panda in PyBullet, pybullet-camera, blobs, trifocal,
    least squares, on the paper's F (170 deg about and 50 cm along the optical axis)."""
    config = uvservo.load_config(CONFIG, ["run.progress=false", "run.record_jacobian=true"])
    pipeline = Pipeline.from_config(config)
    commands = []
    apply = pipeline.robot.apply_velocity

    def spy(qdot, dt):
        commands.append(np.array(qdot, dtype=float))
        return apply(qdot, dt)

    pipeline.robot.apply_velocity = spy
    rec = pipeline.run(config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 2e-3
    assert rec.final_rotation_error_deg < 0.2
    assert 1 <= len(rec.explorations) <= 3
    assert not rec.points_left_image
    used = [J for J in rec.J if np.all(np.isfinite(J))]
    assert len(used) >= rec.iterations // 2 and all(np.shape(J) == (np.shape(rec.s[0])[0], 7) for J in used)
    # every joint explored on its own
    alone = {int(np.flatnonzero(c)[0]) for c in commands if np.count_nonzero(c) == 1}
    assert alone == set(range(7))


@pytest.mark.parametrize("urdf", [PANDA, XARM])
def test_the_jacobian_is_pybullets_own(urdf):
    """The double-precision Jacobian equals calculateJacobian's on a body of its own (a fresh server: PyBullet
    keeps its model per body id, which the shared world reuses)."""
    import os
    import tempfile

    import pybullet as p

    r = robot(urdf, camera_translation_m=(0.05, 0.02, 0.1))
    client = p.connect(p.DIRECT)
    try:
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(r._layout.urdf_text())
        body = p.loadURDF(f.name, useFixedBase=True, physicsClientId=client)
        os.unlink(f.name)
        count = p.getNumJoints(body, physicsClientId=client)
        links = [p.getJointInfo(body, j, physicsClientId=client)[12] for j in range(count)]
        link = links.index(b"uvservo_camera")
        rng = np.random.default_rng(5)
        for _ in range(3):
            q = random_q(r, rng)
            order = r._dof_order
            zeros = [0.0] * r.n_joints
            lin, ang = p.calculateJacobian(
                body, link, [0.0, 0.0, 0.0], q[order].tolist(), zeros, zeros, physicsClientId=client
            )
            J = np.empty((6, r.n_joints))
            J[:, order] = np.vstack([lin, ang])
            assert np.abs(r.jacobian(q) - J).max() < 1e-6
    finally:
        p.disconnect(client)


def test_ik_from_pybullets_solver_in_a_fresh_world():
    """In a process of its own, where the world has loaded no other robot, the solve starts from PyBullet's
    calculateInverseKinematics; the result reaches 1e-9 and keeps the null space toward the start."""
    import subprocess
    import sys

    script = (
        "import numpy as np\n"
        "from uvservo.math.transforms import euler_xyz_deg, make_transform\n"
        "from uvservo_plugins.robots.pybullet_urdf import PybulletUrdfRobot\n"
        "from uvservo.math.kinematics import pose_residual\n"
        "r = PybulletUrdfRobot(urdf='franka_panda/panda.urdf')\n"
        "assert r._pybullet_ik_fresh\n"
        "calls = []\n"
        "ik = r._pybullet_ik\n"
        "r._pybullet_ik = lambda *a: calls.append(1) or ik(*a)\n"
        "T = r.camera_pose() @ make_transform(euler_xyz_deg([5, -10, 120]), [0.05, -0.05, 0.3])\n"
        "q = r.inverse_kinematics(T, r.q_start)\n"
        "e = pose_residual(r.arm.camera_pose(q), T)\n"
        "J = r.jacobian(q)\n"
        "null = (np.eye(7) - np.linalg.pinv(J) @ J) @ (r.q_start - q)\n"
        "print(len(calls), max(np.linalg.norm(e[:3]), np.linalg.norm(e[3:])), np.linalg.norm(null))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    calls, err, null = out.stdout.split()[-3:]
    assert int(calls) == 1 and float(err) < IK_TOLERANCE and float(null) < 1e-4


@pytest.mark.slow
def test_panda_servos_motion_f_in_dynamic_mode():
    config = uvservo.load_config(CONFIG, ["run.progress=false", "robot.mode='dynamic'"])
    rec = Pipeline.from_config(config).run(config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 2e-3 and rec.final_rotation_error_deg < 0.2
    assert len(rec.explorations) <= 3


@pytest.mark.slow
@pytest.mark.parametrize("urdf", [KUKA, XARM])
def test_the_other_shipped_arms_servo_motion_f_from_their_default_start(urdf):
    config = uvservo.load_config(CONFIG, ["run.progress=false", f"robot.urdf='{urdf}'"])
    rec = Pipeline.from_config(config).run(config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 2e-3 and rec.final_rotation_error_deg < 0.2
    assert len(rec.explorations) <= 3


@pytest.mark.parametrize("urdf", [PANDA, XARM])
def test_visual_geometry_loads_the_urdfs_meshes(urdf):
    """Relative mesh paths (the Panda's) and package:// ones (the xArm's) are found beside the URDF."""
    r = robot(urdf, visual_geometry=True)
    shapes = r._p.getVisualShapeData(r._body, physicsClientId=r._client)
    assert len(shapes) >= r.n_joints
    assert all(Path(s[4].decode()).is_file() for s in shapes)
    assert not robot(urdf)._p.getVisualShapeData(robot(urdf)._body, physicsClientId=r._client)
