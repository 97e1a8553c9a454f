"""Eye-to-hand: a camera fixed in the world, the target in the robot's hand, the goal a motion of the target."""

from __future__ import annotations

import numpy as np
import pytest

import uvservo
from uvservo import Pipeline, ScenarioConfig
from uvservo.config import parse_config
from uvservo.errors import ConfigError
from uvservo.math.transforms import euler_xyz_deg, invert_transform, transform_points
from uvservo.sim import Scene, World


def _world():
    return World(uvservo.make("robot", "puma560"), uvservo.make("camera", "pinhole", focal_length_px=800))


@pytest.mark.parametrize("target", ["markers", "tag-box"])
@pytest.mark.parametrize("pivot", ["target", "camera"])
def test_the_goal_moves_the_target_in_the_fixed_cameras_frame(target, pivot):
    world = _world()
    rotation, translation = (10.0, -5.0, 40.0), np.array([0.03, -0.02, 0.1])
    goal = world.set_scenario(
        ScenarioConfig(mount="eye-to-hand", target=target, rotation_deg=rotation, translation_m=tuple(translation),
                       pivot=pivot)
    )
    T_cam = world.camera_pose()
    np.testing.assert_array_equal(goal.T_world_cam_start, goal.T_world_cam_desired)
    start = transform_points(invert_transform(T_cam), world.scene.points_world)
    world.place(goal.q_desired)
    np.testing.assert_array_equal(world.camera_pose(), T_cam)  # the camera did not move with the arm
    at_goal = transform_points(invert_transform(T_cam), world.scene.points_world)
    R = euler_xyz_deg(rotation)
    centre = start.mean(axis=0) if pivot == "target" else np.zeros(3)
    np.testing.assert_allclose(at_goal, (start - centre) @ R.T + centre + translation, atol=1e-8)
    np.testing.assert_allclose(world.target_pose(), goal.T_world_target_desired, atol=1e-8)


def test_by_default_the_target_is_hand_offset_ahead_of_the_hand_and_the_camera_looks_back_at_it():
    world = _world()
    world.set_scenario(ScenarioConfig(mount="eye-to-hand", target="tag-board", hand_offset_m=0.15, target_distance_m=0.9))
    T_hand = world.robot.camera_pose()
    centroid_hand = transform_points(invert_transform(T_hand), world.scene.points_world).mean(axis=0)
    np.testing.assert_allclose(centroid_hand, [0.0, 0.0, 0.15], atol=1e-12)
    T_cam = world.camera_pose()
    centroid_cam = transform_points(invert_transform(T_cam), world.scene.points_world).mean(axis=0)
    np.testing.assert_allclose(centroid_cam, [0.0, 0.0, 0.9], atol=1e-12)
    assert T_cam[:3, 2] @ T_hand[:3, 2] == pytest.approx(-1.0)


def test_a_camera_pose_given_in_the_world_is_where_the_camera_stands():
    world = _world()
    world.place(world.robot.q_start)
    T_hand = world.robot.camera_pose()
    position = tuple(T_hand[:3, 3] + 1.0 * T_hand[:3, 2])
    scenario = ScenarioConfig(mount="eye-to-hand", camera_pose_world=(position, (180.0, 0.0, 0.0)))
    world.set_scenario(scenario)
    np.testing.assert_allclose(world.camera_pose()[:3, 3], position)
    np.testing.assert_allclose(world.camera_pose()[:3, :3], euler_xyz_deg((180.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="eye-to-hand"):
        ScenarioConfig(camera_pose_world=(position, (0.0, 0.0, 0.0)))
    with pytest.raises(ConfigError, match="eye-to-hand"):
        world.set_scenario(ScenarioConfig(mount="eye-to-hand"), Scene(np.eye(4)[:, :3] + 1.0))


def _pipeline(scenario: dict, feature="trifocal", estimator="least-squares", seed=0, **run) -> Pipeline:
    return Pipeline.from_config(
        parse_config(
            {
                "scenario": {"mount": "eye-to-hand", **scenario},
                "robot": {"name": "puma560"},
                "camera": {"name": "pinhole", "focal_length_px": 800},
                "extractor": {"name": "projected"},
                "feature": {"name": feature},
                "estimator": {"name": estimator},
                "control": {"name": "proportional", "gain": 0.2, "beta": 0.05},
                "run": {"max_iterations": 400, "seed": seed, "progress": False, "max_explorations": 3, **run},
            }
        )
    )


MODEST = {"rotation_deg": [5, -5, 30], "translation_m": [0.05, 0.0, 0.1], "pivot": "target"}
ROLL = {"rotation_deg": [0, 0, 170], "translation_m": [0, 0, 0.3], "pivot": "target"}


@pytest.mark.parametrize("scenario", [MODEST, ROLL], ids=["modest", "roll"])
@pytest.mark.parametrize("seed", [0])
def test_trifocal_least_squares_brings_the_target_to_its_goal(scenario, seed):
    record = _pipeline(scenario, seed=seed).run()
    assert record.status == "converged", record.reason
    summary = record.summary()
    assert summary["mount"] == "eye-to-hand" and summary["pose_errors_of"] == "target"
    assert summary["final_position_error_m"] < 2e-3 and summary["final_rotation_error_deg"] < 0.2
    assert summary["explorations"] <= 3
    arrays = record.arrays()
    K = len(arrays["true_T_world_cam"])
    assert arrays["true_T_world_target"].shape == (K, 4, 4)
    assert np.ptp(arrays["true_T_world_cam"], axis=0).max() == 0.0  # the camera stood still
    moved = np.linalg.norm(arrays["true_T_world_target"][-1, :3, 3] - arrays["true_T_world_target"][0, :3, 3])
    assert moved > 0.05


def test_the_evaluation_is_the_targets_pose_error_not_the_cameras():
    pipeline = _pipeline(MODEST, max_iterations=3)
    record = pipeline.run()
    truth = record.truth
    expected = truth.target_pose_errors()
    assert (record.final_position_error_m, record.final_rotation_error_deg) == expected
    assert expected[0] > 1e-3  # three steps: still far from the goal, though the camera is exactly at its "goal"


@pytest.mark.parametrize("estimator", ["broyden", "least-squares", "robust", "rls", "kalman"])
def test_every_estimator_servos_eye_to_hand(estimator):
    small = {"rotation_deg": [0, 0, 15], "translation_m": [0.02, 0.0, 0.05], "pivot": "target"}
    record = _pipeline(small, estimator=estimator, max_iterations=200).run()
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 2e-3


@pytest.mark.parametrize("feature", ["epipolar", "homography", "image-points", "pose"])
def test_every_feature_servos_eye_to_hand(feature):
    small = {"rotation_deg": [0, 0, 15], "translation_m": [0.02, 0.0, 0.05], "pivot": "target"}
    record = _pipeline(small, feature=feature, max_iterations=200).run()
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 2e-3


@pytest.mark.parametrize("config", ["pbvs_f.toml", "calibrated_ibvs_f.toml"])
def test_the_calibrated_baselines_refuse_a_camera_fixed_in_the_room(config):
    from pathlib import Path

    from uvservo.config import load_config

    cfg = load_config(Path(__file__).resolve().parents[1] / "examples" / "configs" / config,
                      ["scenario.mount='eye-to-hand'", "run.progress=false"])
    with pytest.raises(ConfigError, match="eye-to-hand.*online estimator"):
        Pipeline.from_config(cfg).run(cfg.scenario)
