"""Planar targets: homography servos a flat tag board, trifocal and epipolar refuse it saying why,
and the projective frame chooses a non-degenerate six among all the points."""

from itertools import combinations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uvservo.config import parse_config
from uvservo.geometry import homography_dlt, planar_residual_px
from uvservo.geometry.frame import projective_frame, six_point_indices
from uvservo.geometry.synthetic import pose_views, poses_about
from uvservo.math.transforms import euler_xyz_deg, make_transform
from uvservo.pipeline import Pipeline


def _board_pipeline(feature: dict, seed: int = 0) -> Pipeline:
    return Pipeline.from_config(
        parse_config(
            {
                "scenario": {"target": "tag-board", "target_params": {"rows": 2, "cols": 3, "tag_size_m": 0.04},
                             "target_distance_m": 0.8, "rotation_deg": [0, 0, 30], "translation_m": [0, 0, 0.1],
                             "pivot": "camera"},
                "robot": {"name": "puma560"},
                "camera": {"name": "pinhole", "focal_length_px": 800},
                "extractor": {"name": "projected"},
                "feature": feature,
                "estimator": {"name": "least-squares"},
                "control": {"name": "proportional", "gain": 0.2, "beta": 0.05},
                "run": {"max_iterations": 300, "seed": seed, "progress": False, "max_explorations": 3},
            }
        )
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_homography_converges_on_a_flat_board(seed):
    record = _board_pipeline({"name": "homography"}, seed).run()
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 2e-3 and record.final_rotation_error_deg < 0.2
    assert record.summary()["explorations"] <= 3


@pytest.mark.parametrize("name, undetermined", [("trifocal", "trifocal tensor"), ("epipolar", "fundamental")])
def test_trifocal_and_epipolar_refuse_a_flat_board_saying_why_and_what_to_use(name, undetermined):
    record = _board_pipeline({"name": name}).run()
    assert record.status == "degenerate_geometry"
    assert "planar" in record.reason and undetermined in record.reason
    assert "'homography'" in record.reason and "'image-points'" in record.reason


def test_homography_never_planar_refuses_a_flat_board_and_names_the_option():
    record = _board_pipeline({"name": "homography", "planar": "never"}).run()
    assert record.status == "degenerate_geometry"
    assert "planar" in record.reason and "feature.planar" in record.reason


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(-1.0, 1.0), st.floats(0.0, 0.01))
def test_the_planar_homography_feature_is_identity_at_the_goal_and_signed_continuously(seed, t, noise):
    rng = np.random.default_rng(seed)
    from uvservo_plugins.projective_features.homography import HomographyFeature

    g = rng.uniform(-0.1, 0.1, (12, 2))
    X = np.column_stack([g, np.full(12, 0.8)])
    T_d = make_transform(euler_xyz_deg([3, -4, 40]), [0.02, 0.01, 0.1])
    initial, desired = pose_views([np.eye(4), T_d], points=X)
    aux = pose_views(poses_about(np.eye(4), 3, rng), points=X)
    feature = HomographyFeature()
    s_d = feature.start(initial, desired, aux)
    assert feature.planar
    np.testing.assert_allclose(s_d, np.eye(3).reshape(9) / np.sqrt(3))
    np.testing.assert_allclose(feature.compute(initial, desired + noise, desired), s_d, atol=1e-3)
    # along a path the sign never flips: consecutive features stay close
    previous = feature.compute(initial, initial, desired)
    for k in np.linspace(0, 1, 11)[1:]:
        T_c = make_transform(euler_xyz_deg(k * np.array([3, -4, 40]) * (1 + 0.1 * t)), k * T_d[:3, 3])
        (current,) = pose_views([T_c], points=X)
        s = feature.compute(initial, current, desired)
        assert np.linalg.norm(s - previous) < 0.5
        previous = s


def test_planar_residual_tells_a_flat_target_from_a_box():
    rng = np.random.default_rng(0)
    flat = np.column_stack([rng.uniform(-0.1, 0.1, (10, 2)), np.full(10, 0.8)])
    box = flat + np.column_stack([np.zeros((10, 2)), rng.uniform(-0.05, 0.05, 10)])
    T = make_transform(euler_xyz_deg([5, 5, 10]), [0.05, 0.0, 0.05])
    for X, planar in ((flat, True), (box, False)):
        a, b = pose_views([np.eye(4), T], points=X)
        assert (planar_residual_px(b, [a]) < 1e-6) is planar
        H = homography_dlt(a, b)
        assert np.isfinite(H).all()


def _box_points() -> np.ndarray:
    """24 points on three faces of a box (as tags' corners are), the first face's eight first."""
    g = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]) * 0.05
    front = np.column_stack([g, np.zeros(8)])
    side = np.column_stack([np.full(8, 0.06), g[:, 0], g[:, 1] + 0.06])
    top = np.column_stack([g[:, 0], np.full(8, -0.06), g[:, 1] + 0.06])
    return np.vstack([front, side, top]) + [0, 0, 0.8]


def _smallest_tetrahedron(X: np.ndarray) -> float:
    return min(abs(np.linalg.det(np.column_stack([X[list(q)], np.ones(4)]))) for q in combinations(range(len(X)), 4))


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_frame_chooses_six_points_no_four_coplanar_whatever_the_order(seed):
    rng = np.random.default_rng(seed)
    X = _box_points()
    # a shuffle that keeps the first six on one face: the first six are coplanar
    order = np.concatenate([rng.permutation(8), 8 + rng.permutation(16)])
    X = X[order]
    assert _smallest_tetrahedron(X[:6]) < 1e-12
    T_d = make_transform(euler_xyz_deg(rng.uniform(-10, 10, 3)), rng.uniform(-0.03, 0.03, 3) + [0, 0, 0.1])
    initial, desired = pose_views([np.eye(4), T_d], points=X)
    aux = pose_views(poses_about(T_d, 3, rng), points=X)
    six = six_point_indices([initial, desired, *aux])
    assert len(set(six.tolist())) == 6
    assert _smallest_tetrahedron(X[six]) > 1e-6  # no four coplanar (the faces' tetrahedra are ~1e-4 m^3 * 6)
    frame = projective_frame(initial, desired, aux)
    assert frame.rms_px < 1e-6


def test_with_six_points_the_choice_is_those_six():
    views = [np.random.default_rng(0).uniform(0, 1000, (6, 2)) for _ in range(3)]
    np.testing.assert_array_equal(six_point_indices(views), np.arange(6))
