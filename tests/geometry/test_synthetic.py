"""Views of the synthetic target from known cameras: one implementation for every test and check."""

import numpy as np
import pytest

from uvservo.geometry.synthetic import (
    PAPER_K,
    PAPER_POINTS,
    camera_views,
    path_cameras,
    path_pose,
    path_views,
    pinhole_camera,
    pose_views,
    poses_about,
    synthetic_views,
)
from uvservo.math.transforms import euler_xyz_deg, make_transform


def test_camera_and_pose_views_agree():
    T = make_transform(euler_xyz_deg([5.0, -3.0, 40.0]), [0.02, -0.01, 0.1])
    P = pinhole_camera(T[:3, :3], T[:3, 3])
    (by_camera,), (by_pose,) = camera_views([P]), pose_views([T])
    np.testing.assert_allclose(by_camera, by_pose, atol=1e-9)


def test_path_views_are_the_path_cameras_views():
    cameras, views = path_views("D", 0.4)
    for P, P_path, x in zip(cameras, path_cameras("D", 0.4), views):
        assert np.array_equal(P, P_path)
        np.testing.assert_allclose(x, camera_views([P])[0])
    R, C = path_pose("D", 0.4)
    np.testing.assert_allclose(views[1], pose_views([make_transform(R, C)])[0], atol=1e-9)


def test_points_behind_a_pose_are_missing():
    flipped = make_transform(euler_xyz_deg([180.0, 0.0, 0.0]))
    assert np.isnan(pose_views([flipped])[0]).all()


def test_noise_is_seeded_and_its_draws_do_not_depend_on_its_level():
    clean = pose_views([np.eye(4), np.eye(4)])
    a = pose_views([np.eye(4), np.eye(4)], noise_px=0.5, rng=3)
    b = pose_views([np.eye(4), np.eye(4)], noise_px=0.5, rng=np.random.default_rng(3))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert 0.1 < np.std(a[0] - clean[0]) < 1.0
    assert not np.array_equal(a[0], a[1])
    # each view takes one draw whatever the noise: the draws after it are the same
    rng0, rng1 = np.random.default_rng(5), np.random.default_rng(5)
    assert all(np.array_equal(x, y) for x, y in zip(pose_views([np.eye(4)], noise_px=0.0, rng=rng0), clean))
    pose_views([np.eye(4)], noise_px=2.0, rng=rng1)
    assert rng0.normal() == rng1.normal()


def test_bad_noise_is_named():
    with pytest.raises(ValueError, match="noise_px must be >= 0"):
        camera_views([pinhole_camera(np.eye(3), np.zeros(3))], noise_px=-1.0, rng=0)
    with pytest.raises(ValueError, match="needs rng"):
        pose_views([np.eye(4)], noise_px=0.5)


def test_poses_about_a_pose():
    T = make_transform(euler_xyz_deg([0.0, 0.0, 30.0]), [0.0, 0.0, 0.2])
    poses = poses_about(T, 50, 1, rotation_deg=2.0, translation_m=0.02)
    assert len(poses) == 50
    offsets = np.array([(np.linalg.inv(T) @ p)[:3, 3] for p in poses])
    assert 0.01 < offsets.std() < 0.03
    assert all(np.array_equal(p, q) for p, q in zip(poses, poses_about(T, 50, 1)))
    # the teaching views about the desired pose see the whole target
    assert all(np.isfinite(x).all() for x in pose_views(poses, PAPER_K, PAPER_POINTS))
