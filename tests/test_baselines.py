"""The calibrated baselines: classical IBVS (calibrated-ibvs) and PBVS (pose + pbvs).

Their Jacobians are checked against finite differences of the simulated
robot and camera (ground truth is fine here, the components never see it),
their default calibration against the simulated components' defaults, and
their runs on the paper's experiments B and F.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import uvservo
from uvservo import Pipeline, make
from uvservo.errors import ConfigError, LostFeaturesError
from uvservo.math.interaction import (
    camera_jacobian,
    inverse_depth_measurement,
    normalized_points,
    pose_feature,
    pose_interaction_matrix,
    propagate_depths,
)
from uvservo.math.kinematics import PUMA560_DH
from uvservo.math.projection import project_points
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform, transform_points
from uvservo.sim import Scene, simulate
from uvservo.testing import check_component

CONFIGS = Path(__file__).resolve().parents[1] / "examples" / "configs"

#: paper experiment B as overrides of the F configs, and the target's depths in B's desired camera (metres)
B = ("scenario.rotation_deg=[0, 0, 0]", "scenario.translation_m=[0.054, 0.054, -0.054]")
B_DEPTHS_M = "estimator.desired_depths_m=[1.054, 1.004, 1.154, 1.104, 0.904, 1.254]"


def load(name, *overrides):
    return uvservo.load_config(CONFIGS / f"{name}.toml", ["run.progress=false", *overrides])


def run(name, *overrides):
    config = load(name, *overrides)
    return Pipeline.from_config(config).run(config.scenario)


def twist_of(T_a_b, h):
    """The twist ``(6,)`` that moves a frame by ``T_a_b`` in time ``h``, to first order."""
    return np.concatenate([T_a_b[:3, 3], Rotation.from_matrix(T_a_b[:3, :3]).as_rotvec()]) / h


# ------------------------------------------------------------------ the calibration they assume by default


def test_default_calibration_is_the_simulated_components():
    robot = make("robot", "puma560")
    camera = make("camera", "pinhole")
    ibvs = make("jacobian_estimator", "calibrated-ibvs")
    pbvs = make("jacobian_estimator", "pbvs")
    pose = make("projective_feature", "pose")
    np.testing.assert_array_equal(ibvs.K, camera.K)
    np.testing.assert_array_equal(pose.K, camera.K)
    np.testing.assert_array_equal(pose.model_points_m, DEFAULT_TARGET_POINTS_M)
    rng = np.random.default_rng(0)
    lower, upper = robot.joint_limits.T
    for q in rng.uniform(lower, upper, (5, 6)):
        robot.reset(q)
        for est in (ibvs, pbvs):
            np.testing.assert_allclose(est.camera_pose(q), robot.camera_pose(), atol=1e-12)


def test_describe_names_the_calibration():
    for kind, name in (("jacobian_estimator", "calibrated-ibvs"), ("jacobian_estimator", "pbvs"), ("projective_feature", "pose")):
        cls = uvservo.load(kind, name)
        assumed = [f for f, field in cls.Config.model_fields.items() if "calibration assumed" in (field.description or "")]
        expected = {"pose": {"focal_length_px", "principal_point_px", "model_points_m"}}.get(
            name, {"kinematic_model", "urdf", "base_link", "ee_link", "camera_translation_m", "camera_rotation_deg"}
        )
        assert expected <= set(assumed), (name, assumed)


# ------------------------------------------------------------------ the analytic Jacobians


def _true_depths(T_world_cam, X_world):
    return transform_points(invert_transform(T_world_cam), X_world)[:, 2]


def _place_target(robot):
    """The default target in front of the robot's start camera, and the camera and its pose at q."""
    camera = make("camera", "pinhole")
    robot.reset(robot.q_start)
    scene = Scene(transform_points(robot.camera_pose(), DEFAULT_TARGET_POINTS_M))

    def view(q):
        robot.reset(q)
        return camera.render(robot.camera_pose(), scene).points, robot.camera_pose()

    return scene, view


def test_camera_jacobian_matches_finite_differences_of_the_robot():
    robot = make("robot", "puma560")
    q = robot.q_start + np.radians([5.0, -3.0, 4.0, 10.0, 7.0, -20.0])
    T_fc = make_transform(euler_xyz_deg(robot.config.camera_rotation_deg), robot.config.camera_translation_m)
    J = camera_jacobian(PUMA560_DH, q, T_fc)
    h = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = h
        robot.reset(q - dq)
        T_minus = robot.camera_pose()
        robot.reset(q + dq)
        np.testing.assert_allclose(twist_of(invert_transform(T_minus) @ robot.camera_pose(), 2 * h), J[:, j], atol=1e-6)


def test_calibrated_ibvs_jacobian_matches_finite_differences_of_robot_and_camera():
    robot = make("robot", "puma560")
    scene, view = _place_target(robot)
    q = robot.q_start + np.radians([4.0, -2.0, 3.0, 5.0, -6.0, 30.0])
    points, T = view(q)
    depths = _true_depths(T, scene.points_world)
    est = make("jacobian_estimator", "calibrated-ibvs", desired_depths_m=tuple(depths))
    est.reset(6, 12)
    est.update(q, points.ravel())
    J = est.jacobian(q)
    h = 1e-6
    J_fd = np.column_stack(
        [(view(q + h * e)[0].ravel() - view(q - h * e)[0].ravel()) / (2 * h) for e in np.eye(6)]
    )
    assert np.abs(J - J_fd).max() < 1e-4 * np.abs(J_fd).max()


def test_pbvs_jacobian_matches_finite_differences_of_robot_camera_and_pose():
    robot = make("robot", "puma560")
    _, view = _place_target(robot)
    feature = make("projective_feature", "pose")
    est = make("jacobian_estimator", "pbvs")
    q_d = robot.q_start + np.radians([2.0, 3.0, -2.0, 4.0, 5.0, 100.0])
    q = robot.q_start + np.radians([4.0, -2.0, 3.0, 5.0, -6.0, 30.0])
    initial, desired = view(robot.q_start)[0], view(q_d)[0]
    assert np.all(feature.start(initial, desired) == 0.0)
    s_of = lambda q: feature.compute(initial, view(q)[0], desired)  # noqa: E731
    est.reset(6, 6)
    est.update(q, s_of(q))
    J = est.jacobian(q)
    h = 1e-6
    J_fd = np.column_stack([(s_of(q + h * e) - s_of(q - h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(J, J_fd, atol=1e-5 * np.abs(J_fd).max())


def test_pose_feature_is_the_true_relative_pose():
    robot = make("robot", "puma560")
    _, view = _place_target(robot)
    feature = make("projective_feature", "pose")
    (initial, _), (desired, T_d) = view(robot.q_start), view(robot.q_start + np.radians([0, 2, -3, 0, 4, 120]))
    current, T_c = view(robot.q_start + np.radians([1, -1, 2, 3, -2, 10]))
    feature.start(initial, desired)
    np.testing.assert_allclose(feature.compute(initial, current, desired), pose_feature(invert_transform(T_d) @ T_c), atol=1e-9)


def test_pose_interaction_matrix_matches_finite_differences():
    T_d = make_transform(euler_xyz_deg([30, -50, 150]), [0.1, 0.2, 0.3])
    T_c = make_transform(euler_xyz_deg([-20, 10, -40]), [0.0, -0.1, 0.5])
    s_of = lambda T: pose_feature(invert_transform(T_d) @ T)  # noqa: E731
    L = pose_interaction_matrix(s_of(T_c))
    h = 1e-6
    for i, tw in enumerate(h * np.eye(6)):
        plus = T_c @ make_transform(Rotation.from_rotvec(tw[3:]).as_matrix(), tw[:3])
        minus = T_c @ make_transform(Rotation.from_rotvec(-tw[3:]).as_matrix(), -tw[:3])
        np.testing.assert_allclose((s_of(plus) - s_of(minus)) / (2 * h), L[:, i], atol=1e-6)


def test_inverse_depth_from_two_views_and_their_relative_pose():
    X = DEFAULT_TARGET_POINTS_M
    K = make("camera", "pinhole").K
    T_a = make_transform(euler_xyz_deg([2, -1, 5]), [0.01, 0.0, -0.02])
    T_b = T_a @ make_transform(euler_xyz_deg([3, -2, 10]), [0.05, -0.02, 0.1])
    x_a, x_b = (normalized_points(project_points(K, T, X), K) for T in (T_a, T_b))
    rho, weight = inverse_depth_measurement(x_a, x_b, invert_transform(T_a) @ T_b)
    np.testing.assert_allclose(1.0 / rho, _true_depths(T_b, X), rtol=1e-9)
    assert np.all(weight > 0)
    np.testing.assert_allclose(
        propagate_depths(x_a, _true_depths(T_a, X), invert_transform(T_a) @ T_b), _true_depths(T_b, X), rtol=1e-12
    )
    rho, weight = inverse_depth_measurement(x_a, x_a, np.eye(4))  # no baseline, no information
    assert np.all(weight == 0) and np.all(rho == 0)


# ------------------------------------------------------------------ runs


def test_calibrated_ibvs_converges_on_b_without_exploring():
    config = load("calibrated_ibvs_f", *B, B_DEPTHS_M)
    pipeline = Pipeline.from_config(config)
    servo = pipeline.servo()

    def no_exploration(*args, **kwargs):
        raise AssertionError("an analytic estimator must not need exploratory motions")

    servo.explorer.jacobian = no_exploration
    rec = simulate(servo, config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.explorations == [] and rec.declined_explorations == []
    assert rec.exploratory_travel_rad == 0.0  # no motion at teaching either
    assert rec.final_position_error_m < 1e-4 and rec.final_rotation_error_deg < 0.01
    assert rec.max_retreat_m < 1e-3


def test_estimated_depth_converges_on_b_from_one_wrong_depth_and_finds_the_true_depths():
    """One depth for every point makes IBVS unstable on this non-planar target; estimating 1/Z per point does not."""
    constant = run("calibrated_ibvs_f", *B, "estimator.desired_depths_m=none", "estimator.depth_m=1.0")
    assert constant.status != "converged"
    config = load("calibrated_ibvs_f", *B, "estimator.desired_depths_m=none", "estimator.depth_m=1.0", "estimator.depth=estimated")
    pipeline = Pipeline.from_config(config)
    rec = pipeline.run(config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-4
    true_depths = _true_depths(rec.truth.T_world_cam[-1], rec.truth.target_world)
    np.testing.assert_allclose(pipeline.estimator.depths_m, true_depths, rtol=1e-3)


@pytest.mark.parametrize("overrides", [B, ()], ids=["B", "F"])
def test_pbvs_converges_on_a_straight_camera_path(overrides):
    rec = run("pbvs_f", *overrides)
    assert rec.status == "converged", rec.reason
    assert rec.explorations == []
    assert rec.final_position_error_m < 1e-4 and rec.final_rotation_error_deg < 0.01
    assert not rec.points_left_image
    # the camera centre goes to the goal on a straight line in the desired frame (an arc of a few per cent
    # where the steps turn the camera fast), never farther from the target
    assert rec.max_retreat_m < 1e-3
    centres = np.array([T[:3, 3] for T in rec.truth.T_world_cam])
    goal = rec.truth.T_world_cam_desired[:3, 3]
    direction = (centres[0] - goal) / np.linalg.norm(centres[0] - goal)
    off_line = np.linalg.norm((centres - goal) - np.outer((centres - goal) @ direction, direction), axis=1)
    assert off_line.max() < 0.05 * np.linalg.norm(centres[0] - goal)


def test_classical_ibvs_retreats_on_f_where_pbvs_does_not():
    """170 deg about the optical axis: the points go to their goals on straight image lines, so the camera backs
    away along the optical axis (the known IBVS retreat); PBVS turns in place."""
    ibvs = run("calibrated_ibvs_f")
    pbvs = run("pbvs_f")
    assert ibvs.max_retreat_m > 0.4, ibvs.max_retreat_m
    assert pbvs.max_retreat_m < 1e-3
    # the estimated depths grow as the camera backs away, and the retreat takes it to a joint limit
    estimated = run("calibrated_ibvs_f", "estimator.depth=estimated")
    assert estimated.status == "joint_limit", estimated.reason
    assert estimated.max_retreat_m > 0.4


def test_pbvs_with_a_wrong_focal_length_still_reaches_the_taught_view():
    """Both poses come from the same wrong intrinsics, so s = 0 is still the taught view."""
    rec = run("pbvs_f", *B, "feature.focal_length_px=880")
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-3


# ------------------------------------------------------------------ wrong calibrations: clear errors


@pytest.mark.parametrize(
    "kind, name, params, words",
    [
        ("jacobian_estimator", "calibrated-ibvs", {"focal_length_px": 0.0}, ["focal_length_px", "greater than 0"]),
        ("projective_feature", "pose", {"focal_length_px": -800.0}, ["focal_length_px", "greater than 0"]),
        ("jacobian_estimator", "calibrated-ibvs", {"desired_depths_m": (1.0, -0.5)}, ["desired_depths_m", "> 0"]),
        ("jacobian_estimator", "calibrated-ibvs", {"depth": "guessed"}, ["depth", "desired", "estimated"]),
        ("jacobian_estimator", "pbvs", {"kinematic_model": "ur5"}, ["kinematic_model", "puma560"]),
        ("projective_feature", "pose", {"model_points_m": ((0, 0, 1), (0, 0, 1), (0, 0, 1))}, ["model_points_m", "at least 4"]),
        ("projective_feature", "pose", {"model_points_m": tuple((0.1 * k, 0, 1) for k in range(5))}, ["model_points_m", "collinear"]),
    ],
)
def test_invalid_calibration_is_a_config_error_naming_it(kind, name, params, words):
    with pytest.raises(ConfigError) as err:
        make(kind, name, **params)
    for word in words:
        assert word in str(err.value)


def test_model_of_the_wrong_point_count_is_named():
    feature = make("projective_feature", "pose", model_points_m=tuple(map(tuple, DEFAULT_TARGET_POINTS_M[:5])))
    views = [project_points(make("camera", "pinhole").K, np.eye(4), DEFAULT_TARGET_POINTS_M)] * 2
    with pytest.raises(ConfigError, match=r"model_points_m has 5 points, but the initial view has 6"):
        feature.start(views[0], views[1])


def test_desired_depths_of_the_wrong_point_count_are_named():
    est = make("jacobian_estimator", "calibrated-ibvs", desired_depths_m=(1.0, 1.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match=r"desired_depths_m gives 4 depths, but the image has 6 points"):
        est.reset(6, 12)


def test_pbvs_with_image_point_features_says_which_feature_it_needs():
    est = make("jacobian_estimator", "pbvs")
    est.reset(6, 12)
    with pytest.raises(ConfigError, match=r"6 pose features .* 'pose' feature; the run has 12"):
        est.update(np.zeros(6), np.zeros(12))
    # a component finding that its parameters do not fit the run is a ConfigError (exit 2), raised on by the
    # servo's fault path once the robot is stopped
    with pytest.raises(ConfigError, match=r"the run has 12 features\. Set feature\.name = \"pose\""):
        run("pbvs_f", "feature.name='image-points'")


def test_a_kinematic_model_of_other_joints_is_named():
    with pytest.raises(ValueError, match=r"kinematic model 'puma560' has 6 joints, but the robot has 7"):
        make("jacobian_estimator", "calibrated-ibvs").reset(7, 12)


def test_pose_needs_four_visible_points():
    feature = make("projective_feature", "pose")
    K = make("camera", "pinhole").K
    view = project_points(K, np.eye(4), DEFAULT_TARGET_POINTS_M)
    feature.start(view, view)
    current = view.copy()
    current[:3] = np.nan
    with pytest.raises(LostFeaturesError, match=r"points \[0, 1, 2\] are missing .* at least 4"):
        feature.compute(view, current, view)
    current = view.copy()
    current[:2] = np.nan  # four left: still a pose
    np.testing.assert_allclose(feature.compute(view, current, view), 0.0, atol=1e-6)


def test_estimated_depth_variant_passes_the_conformance_kit():
    check_component("jacobian_estimator", (uvservo.load("jacobian_estimator", "calibrated-ibvs"), {"depth": "estimated"}))



# ------------------------------------------------------------------ the kinematic model: the PUMA's DH table or a URDF


def test_a_urdf_selects_the_urdf_chain_and_its_joints():
    pytest.importorskip("pybullet_data")
    est = make("jacobian_estimator", "calibrated-ibvs", urdf="franka_panda/panda.urdf", ee_link="panda_hand")
    assert est.config.kinematic_model == "urdf" and est.model.n_joints == 7
    est.reset(7, 12)
    with pytest.raises(ValueError, match=r"kinematic model 'urdf' \(franka_panda/panda.urdf, panda_link0..panda_hand\) has 7"):
        est.reset(6, 12)


def test_the_pumas_own_urdf_gives_the_baselines_the_dh_models_jacobian(tmp_path):
    from uvservo_plugins._pybullet_world import dh_urdf

    robot = make("robot", "puma560")
    path = tmp_path / "puma560.urdf"
    path.write_text(dh_urdf(np.array(PUMA560_DH), robot.joint_limits, np.eye(4)))
    rng = np.random.default_rng(3)
    for name in ("calibrated-ibvs", "pbvs"):
        dh = make("jacobian_estimator", name)
        urdf = make("jacobian_estimator", name, urdf=str(path), base_link="base", ee_link="link6")
        for q in rng.uniform(*robot.joint_limits.T, (5, 6)):
            np.testing.assert_allclose(urdf.camera_pose(q), dh.camera_pose(q), atol=1e-11)
            np.testing.assert_allclose(urdf.camera_jacobian(q), dh.camera_jacobian(q), atol=1e-11)


def test_a_urdf_camera_jacobian_is_the_derivative_of_its_camera_pose():
    pytest.importorskip("pybullet_data")
    est = make("jacobian_estimator", "pbvs", urdf="kuka_iiwa/model.urdf", camera_translation_m=(0.02, 0.0, 0.05))
    q = np.radians([10.0, -20.0, 30.0, -40.0, 50.0, -60.0, 70.0])
    J, h = est.camera_jacobian(q), 1e-6
    for j in range(7):
        dq = np.zeros(7)
        dq[j] = h
        np.testing.assert_allclose(
            twist_of(invert_transform(est.camera_pose(q - dq)) @ est.camera_pose(q + dq), 2 * h), J[:, j], atol=1e-6
        )


@pytest.mark.parametrize(
    "params, words",
    [
        ({"kinematic_model": "puma560", "urdf": "kuka_iiwa/model.urdf"}, ["urdf describe a URDF chain", "'puma560'"]),
        ({"kinematic_model": "puma560", "ee_link": "link6"}, ["ee_link describe a URDF chain"]),
        ({"kinematic_model": "urdf"}, ["kinematic_model = 'urdf' needs urdf"]),
        ({"urdf": "no_such_arm.urdf"}, ["urdf 'no_such_arm.urdf'", "not found"]),
        ({"urdf": "kuka_iiwa/model.urdf", "ee_link": "hand"}, ["ee_link 'hand' is not a link", "lbr_iiwa_link_7"]),
        ({"urdf": "franka_panda/panda.urdf"}, ["branches", "panda_leftfinger", "give ee_link"]),
    ],
)
def test_an_invalid_kinematic_model_is_a_config_error_naming_it(params, words):
    pytest.importorskip("pybullet_data")
    with pytest.raises(ConfigError) as err:
        make("jacobian_estimator", "calibrated-ibvs", **params)
    for word in words:
        assert word in str(err.value)


def test_the_urdf_chains_are_kit_conformant():
    pytest.importorskip("pybullet_data")
    check_component("jacobian_estimator", (uvservo.load("jacobian_estimator", "pbvs"), {"urdf": "kuka_iiwa/model.urdf"}))
