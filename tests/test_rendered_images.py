"""Rendered marker images and the blob extractor that finds the points again."""

import numpy as np
import pytest

import uvservo
from uvservo import Observation, Scene
from uvservo.geometry.synthetic import pose_views
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import euler_xyz_deg, make_transform

#: camera poses T_world_cam turning up to 140 deg about the optical axis
POSES = [make_transform(euler_xyz_deg([2 * k, -3 * k, 35 * k]), [0.01 * k, -0.01 * k, 0.08 * k]) for k in range(5)]


@pytest.mark.parametrize("radius", [4.0, 6.0, 9.0])
def test_blob_centroids_match_the_projection(radius):
    cam = uvservo.make("cameras", "rendered", marker_radius_px=radius)
    blobs = uvservo.make("feature_extractors", "blobs")
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    for T, truth in zip(POSES, pose_views(POSES, cam.K, scene.points_world)):
        found = blobs.extract(cam.render(T, scene))
        assert not found.missing.any()
        assert list(found.ids) == list(scene.ids)
        assert np.max(np.linalg.norm(found.xy - truth, axis=1)) < 0.1


def test_points_outside_the_image_are_missing():
    cam = uvservo.make("cameras", "rendered")
    blobs = uvservo.make("feature_extractors", "blobs")
    points = np.array([[0.0, 0.0, 1.0], [2.0, 0.0, 1.0], [0.05, 0.05, -1.0]])
    found = blobs.extract(cam.render(np.eye(4), Scene(points)))
    assert found.missing.tolist() == [False, True, True]


def test_a_duplicated_id_is_missing_not_guessed():
    image = np.zeros((200, 200), np.uint8)
    image[50:60, 50:60] = 250  # id 0
    image[120:130, 120:130] = 250  # id 0 again
    image[50:60, 120:130] = 238  # id 1
    found = uvservo.make("feature_extractors", "blobs").extract(
        Observation(image_size=(200, 200), image=image, ids=np.array([0, 1]))
    )
    assert found.missing.tolist() == [True, False]
    assert np.allclose(found.xy[1], [125.0, 55.0])


def test_image_noise_is_seeded_and_detection_survives_it():
    cam = uvservo.make("cameras", "rendered", image_noise_std=4.0)
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    cam.reseed(7)
    a = cam.render(np.eye(4), scene).image
    cam.reseed(7)
    b = cam.render(np.eye(4), scene).image
    assert np.array_equal(a, b)
    found = uvservo.make("feature_extractors", "blobs", threshold=30).extract(cam.render(np.eye(4), scene))
    (truth,) = pose_views([np.eye(4)], cam.K, scene.points_world)
    assert not found.missing.any()
    assert np.max(np.linalg.norm(found.xy - truth, axis=1)) < 0.5


def test_bad_input_is_named():
    blobs = uvservo.make("feature_extractors", "blobs")
    with pytest.raises(ValueError, match="needs an observation with an image"):
        blobs.extract(Observation(image_size=(10, 10), points=np.zeros((1, 2)), ids=np.array([0])))
    with pytest.raises(ValueError, match="uint8"):
        blobs.extract(Observation(image_size=(10, 10), image=np.zeros((10, 10)), ids=np.array([0])))
    cam = uvservo.make("cameras", "rendered", level_step=60)
    with pytest.raises(ValueError, match="grey levels"):
        cam.render(np.eye(4), Scene(DEFAULT_TARGET_POINTS_M))
