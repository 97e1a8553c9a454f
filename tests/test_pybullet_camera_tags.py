"""pybullet-camera on a tag target: the scene's tags drawn as textured faces, found by apriltag where the pinhole
(or the lens) projects the target's 3-D corners; marker scenes are left as they were."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import uvservo
from uvservo.errors import ConfigError
from uvservo.interfaces import Observation
from uvservo.math.distortion import distort_pixels
from uvservo.math.projection import project_points
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo.sim import Scene
from uvservo_plugins._pybullet_tags import facing_pose, make_tag_target, render_world, target_box
from uvservo_plugins.cameras.pybullet_camera import TAG_SUPERSAMPLING
from uvservo_plugins.feature_extractors.apriltag import AprilTagFeatureExtractor

WEBCAM = (-0.25, 0.08, 0.0, 0.0, 0.0)
#: the target's pose in the world: anything but the identity, so that a frame mix-up shows
T_WORLD_TARGET = make_transform(euler_xyz_deg([10.0, 20.0, 30.0]), np.array([0.3, -0.2, 0.5]))
#: how each target is turned toward the camera, and how far it is (every tagged face in view)
VIEWS = {"tag-board": ((0.0, 0.0, 0.0), 1.0), "tag-box": ((45.0, 35.0, 0.0), 0.8), "tag-angled": ((0.0, 0.0, 0.0), 1.0)}
WITHIN_PX = 0.4

if "tags" in {f.name for f in dataclasses.fields(Scene)}:
    def tag_scene(target, T_world_target):
        return Scene(target.transformed(T_world_target), target.ids, tags=target, T_world_target=T_world_target)
else:  # a scene as uvservo.sim's will be: the camera reads tags and T_world_target by name
    @dataclasses.dataclass(frozen=True)
    class _TagScene:
        points_world: np.ndarray
        ids: np.ndarray
        tags: object
        T_world_target: np.ndarray

    def tag_scene(target, T_world_target):
        return _TagScene(target.transformed(T_world_target), target.ids, target, T_world_target)


@pytest.fixture(scope="module")
def extractor():
    return AprilTagFeatureExtractor()


def _poses(name, seed, count, offset_m=(0.0, 0.0, 0.0)):
    """Camera poses about the view of ``name`` (the camera moved by ``offset_m`` in its own frame, to put the
    target off the image centre): the view itself (edges along the rows), then seeded turns and shifts."""
    rng = np.random.default_rng(seed)
    target = make_tag_target(name)
    rotation, distance = VIEWS[name]
    base = T_WORLD_TARGET @ invert_transform(facing_pose(target, distance, rotation)) @ make_transform(None, offset_m)
    poses = [base]
    for _ in range(count - 1):
        turn = euler_xyz_deg([*rng.uniform(-8.0, 8.0, 2), rng.uniform(-180.0, 180.0)])
        poses.append(base @ make_transform(turn, rng.uniform(-0.04, 0.04, 3)))
    return target, poses


def _errors(camera, extractor, scene, T_world_cam, distortion=None):
    """Detected minus projected corners, px ``(N,)``, from the camera's image and the ids the scene names."""
    observation = camera.render(T_world_cam, scene)
    assert observation.image.dtype == np.uint8 and observation.image.shape == (1000, 1000)
    found = extractor.extract(observation)
    truth = project_points(camera.K, T_world_cam, scene.points_world)
    if distortion is not None:
        truth = distort_pixels(truth, camera.K, distortion)
    assert np.array_equal(found.ids, scene.ids) and np.isfinite(found.xy).all(), "every corner is found"
    return np.linalg.norm(found.xy - truth, axis=1), observation


@pytest.mark.parametrize("name", list(VIEWS))
@pytest.mark.parametrize("seed", [19])
def test_the_tags_land_where_the_pinhole_projects_their_corners(extractor, name, seed):
    camera = uvservo.make("cameras", "pybullet-camera")
    assert camera.config.supersampling is None  # the tag target's default, TAG_SUPERSAMPLING
    target, poses = _poses(name, seed, 3)
    scene = tag_scene(target, T_WORLD_TARGET)
    for T_world_cam in poses:
        errors, observation = _errors(camera, extractor, scene, T_world_cam)
        assert errors.max() <= WITHIN_PX, f"worst corner {errors.max():.3f} px off at {TAG_SUPERSAMPLING}x"
        image = observation.image
        # TinyRenderer's white background, outside the target's box too
        x0, y0, x1, y1 = target_box(camera.K, T_world_cam, camera._world.tag_outline_world(), (1000, 1000))
        assert (image[:y0] == 255).all() and (image[y1:] == 255).all()
        assert (image[:, :x0] == 255).all() and (image[:, x1:] == 255).all()
        assert (image[y0:y1, x0:x1] < 50).mean() > 0.05, "the tags' black is drawn"


def test_the_box_is_the_whole_image_within_the_renderers_rounding():
    target, (T_world_cam, *_) = _poses("tag-box", 3, 1)
    scene = tag_scene(target, T_WORLD_TARGET)
    camera = uvservo.make("cameras", "pybullet-camera", supersampling=2)
    boxed = camera.render(T_world_cam, scene).image
    full = uvservo.make("cameras", "pybullet-camera", supersampling=2, region="full").render(T_world_cam, scene).image
    assert np.mean(boxed != full) < 1e-3
    # the camera draws what the tags' reference renderer draws
    box = target_box(camera.K, T_world_cam, camera._world.tag_outline_world(), (1000, 1000))
    reference = render_world(camera._world, camera.K, T_world_cam, (1000, 1000), supersampling=2, box=box)
    assert np.array_equal(boxed, reference)


def test_one_times_supersampling_is_measurably_worse(extractor):
    # the default is there for a reason: TinyRenderer's aliased edges at 1x
    target, poses = _poses("tag-angled", 19, 3)
    scene = tag_scene(target, T_WORLD_TARGET)
    camera = uvservo.make("cameras", "pybullet-camera", supersampling=1)
    worst = max(_errors(camera, extractor, scene, T)[0].max() for T in poses)
    assert worst > WITHIN_PX


@pytest.mark.parametrize("name, offset_m", [("tag-board", (0.22, 0.18, 0.0)), ("tag-box", (0.12, 0.1, 0.0))])
def test_through_a_lens_the_tags_land_at_the_distorted_projection(extractor, name, offset_m):
    camera = uvservo.make("cameras", "pybullet-camera", distortion=WEBCAM)
    # toward the image's corner, where the lens moves the corners most
    target, poses = _poses(name, 7, 3, offset_m)
    scene = tag_scene(target, T_WORLD_TARGET)
    for T_world_cam in poses:
        errors, observation = _errors(camera, extractor, scene, T_world_cam, WEBCAM)
        assert errors.max() <= WITHIN_PX, f"worst corner {errors.max():.3f} px off the distorted projection"
        # the lens moves the corners by pixels, five times the tolerance: the ideal projection would not do
        ideal = project_points(camera.K, T_world_cam, scene.points_world)
        assert np.abs(distort_pixels(ideal, camera.K, WEBCAM) - ideal).max() > 2.0
        assert (observation.image[:5] == 255).all() and (observation.image[:, -5:] == 255).all()


def test_through_a_lens_the_box_is_the_whole_canvas_within_the_renderers_rounding():
    target, (T_world_cam, *_) = _poses("tag-angled", 5, 1)
    scene = tag_scene(target, T_WORLD_TARGET)
    boxed = uvservo.make("cameras", "pybullet-camera", distortion=WEBCAM, supersampling=2).render(T_world_cam, scene)
    full = uvservo.make("cameras", "pybullet-camera", distortion=WEBCAM, supersampling=2, region="full")
    assert np.mean(boxed.image != full.render(T_world_cam, scene).image) < 1e-3


def test_markers_after_tags_render_as_before():
    # the same shared world: the tags are replaced by the marker spheres, drawn on black as before
    target, (T_world_cam, *_) = _poses("tag-board", 0, 1)
    camera = uvservo.make("cameras", "pybullet-camera")
    markers = Scene(target.transformed(T_WORLD_TARGET)[:6])
    before = camera.render(T_world_cam, markers).image
    camera.render(T_world_cam, tag_scene(target, T_WORLD_TARGET))
    after = camera.render(T_world_cam, markers).image
    assert np.array_equal(before, after) and (after == 0).mean() > 0.9
    assert camera._world.target_kind == "markers"


def test_marker_spheres_through_a_lens_refuse_supersampling_above_four():
    camera = uvservo.make("cameras", "pybullet-camera", distortion=WEBCAM, supersampling=8)
    target, (T_world_cam, *_) = _poses("tag-board", 0, 1)
    with pytest.raises(ValueError, match="supersampling 1..4"):
        camera.render(T_world_cam, Scene(target.transformed(T_WORLD_TARGET)[:6]))


def test_supersampling_above_eight_is_refused():
    with pytest.raises(ConfigError, match="supersampling"):
        uvservo.make("cameras", "pybullet-camera", supersampling=9)


def test_an_observation_names_the_scene_ids(extractor):
    target, (T_world_cam, *_) = _poses("tag-board", 0, 1)
    observation = uvservo.make("cameras", "pybullet-camera", supersampling=2).render(
        T_world_cam, tag_scene(target, T_WORLD_TARGET))
    assert np.array_equal(observation.ids, target.ids)
    # the pixels alone give the same tags
    alone = extractor.extract(Observation(image_size=(1000, 1000), image=observation.image))
    assert sorted(alone.ids.tolist()) == sorted(target.ids.tolist())
