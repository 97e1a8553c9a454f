"""Tag targets selected in [scenario]: their scene, their point order, and kinematic runs on them."""

from __future__ import annotations

import numpy as np
import pytest

import uvservo
from uvservo import Pipeline, RunConfig, ScenarioConfig
from uvservo.config import parse_config
from uvservo.errors import ConfigError
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import invert_transform, transform_points
from uvservo.sim import Scene, World, scenario_target
from uvservo.sim.targets import spread_first

from uvservo_plugins._pybullet_tags import facing_pose, make_tag_target


def _world():
    return World(uvservo.make("robot", "puma560"), uvservo.make("camera", "pinhole", focal_length_px=800))


def test_markers_scene_is_the_default_points_in_the_start_camera_frame():
    world = _world()
    goal = world.set_scenario(ScenarioConfig(translation_m=(0.05, 0.0, 0.0)))
    expected = transform_points(goal.T_world_cam_start, DEFAULT_TARGET_POINTS_M)
    assert np.array_equal(world.scene.points_world, expected)  # bit for bit, as before tag targets
    assert world.scene.tags is None and world.scene.T_world_target is None
    assert goal.mount == "eye-in-hand" and goal.T_world_target_start is None


@pytest.mark.parametrize("name, turn", [("tag-box", (45, 35, 0)), ("tag-angled", (0, 0, 0)), ("tag-board", (0, 0, 0))])
def test_tag_scene_is_the_targets_corners_before_the_start_camera(name, turn):
    world = _world()
    scenario = ScenarioConfig(target=name, target_distance_m=0.7, target_turn_deg=turn)
    goal = world.set_scenario(scenario)
    scene = world.scene
    tags = make_tag_target(name)
    T_world_target = goal.T_world_cam_start @ facing_pose(tags, 0.7, turn)
    np.testing.assert_allclose(scene.T_world_target, T_world_target, atol=1e-12)
    assert scene.tags is not None and sorted(scene.ids) == sorted(tags.ids)
    by_id = dict(zip(tags.ids, tags.transformed(T_world_target)))
    np.testing.assert_allclose(scene.points_world, [by_id[i] for i in scene.ids], atol=1e-12)
    centroid_cam = transform_points(invert_transform(goal.T_world_cam_start), scene.points_world).mean(axis=0)
    np.testing.assert_allclose(centroid_cam, [0.0, 0.0, 0.7], atol=1e-12)


@pytest.mark.parametrize("name", ["tag-box", "tag-angled"])
def test_the_first_six_points_of_a_non_planar_tag_target_are_in_general_position(name):
    target = scenario_target(ScenarioConfig(target=name))
    six = target.points[:6]
    for skip in range(6):  # no four of them coplanar
        rest = np.delete(six, skip, axis=0)
        for k in range(5):
            four = np.delete(rest, k, axis=0)
            assert abs(np.linalg.det(four[1:] - four[0])) > 1e-6
    # the tags' own order would start with one tag's four coplanar corners
    tags = make_tag_target(name)
    assert abs(np.linalg.det(tags.points[1:4] - tags.points[0])) < 1e-12


def test_spread_first_keeps_every_point_once():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(20, 3))
    order = spread_first(P)
    assert sorted(order) == list(range(20))
    assert list(order[6:]) == sorted(order[6:])


def test_scenario_refuses_a_mix_of_targets():
    with pytest.raises(ValueError, match="target_params"):
        ScenarioConfig(target_params={"rows": 1})
    with pytest.raises(ValueError, match="points_m"):
        ScenarioConfig(target="tag-board", points_m=[[0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 2]])
    with pytest.raises(ValueError, match="target"):
        ScenarioConfig(target="tag-ball")
    with pytest.raises(ConfigError, match="tag-board"):
        scenario_target(ScenarioConfig(target="tag-board", target_params={"rowz": 2}))


def _pipeline(scenario: dict, feature: str = "trifocal", seed: int = 0) -> Pipeline:
    return Pipeline.from_config(
        parse_config(
            {
                "scenario": scenario,
                "robot": {"name": "puma560"},
                "camera": {"name": "pinhole", "focal_length_px": 800},
                "extractor": {"name": "projected"},
                "feature": {"name": feature},
                "estimator": {"name": "least-squares"},
                "control": {"name": "proportional", "gain": 0.2, "beta": 0.05},
                "run": {"max_iterations": 300, "seed": seed, "progress": False, "max_explorations": 3},
            }
        )
    )


@pytest.mark.parametrize("seed", [0])
def test_a_kinematic_run_on_the_tag_box_converges(seed):
    scenario = {"target": "tag-box", "target_turn_deg": [45, 35, 0], "rotation_deg": [0, 0, 30],
                "translation_m": [0, 0, 0.1]}
    record = _pipeline(scenario, seed=seed).run()
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 2e-3 and record.final_rotation_error_deg < 0.2
    assert record.summary()["explorations"] <= 3


def test_trifocal_on_a_flat_board_fails_at_teaching_saying_the_target_is_planar():
    record = _pipeline({"target": "tag-board", "rotation_deg": [0, 0, 30], "translation_m": [0, 0, 0.1]}).run()
    assert record.status == "degenerate_geometry"
    assert "planar" in record.reason


def test_a_scene_with_tags_needs_their_pose():
    with pytest.raises(ValueError, match="T_world_target"):
        Scene(np.zeros((4, 3)), tags=object())
