"""Textured tag targets in the PyBullet world: where their corners render, and what replacing them leaves.

Each image is rendered with ``p.getCameraImage`` through the matrices the
``pybullet-camera`` builds (``render_world``), the tags are found by the
``apriltag`` extractor from the pixels alone, and the corners are compared
with the pinhole projection of the target's 3-D corners.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, seed, settings
from hypothesis import strategies as st

from uvservo.interfaces import Observation
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo_plugins._pybullet_tags import (
    TAG_TARGETS,
    face_mesh,
    facing_pose,
    make_tag_target,
    outline_world,
    render_world,
    target_box,
)
from uvservo_plugins._pybullet_world import World
from uvservo_plugins.tags import box_target
from uvservo_plugins.feature_extractors.apriltag import AprilTagFeatureExtractor

SIZE = (1000, 1000)
K = intrinsic_matrix(800.0, 500.0, 500.0)  # the pybullet-camera's default
#: the target's pose in the world: anything but the identity, so a frame mix-up shows
T_WORLD_TARGET = make_transform(euler_xyz_deg([10.0, 20.0, 30.0]), np.array([0.3, -0.2, 0.5]))
#: how each target is turned toward the camera, and how far it is: the box shows its front, right and top,
#: each at about 59 degrees from its normal, so that its tags are 20 px across at 1 m; 0.8 m gives them 25
VIEWS = {"tag-board": ((0.0, 0.0, 0.0), 1.0), "tag-box": ((45.0, 35.0, 0.0), 0.8), "tag-angled": ((0.0, 0.0, 0.0), 1.0)}
#: TinyRenderer does not anti-alias: an edge along the image's rows or columns moves in steps of a whole
#: pixel at 1x. Edges a degree off the rows put a corner 0.37 px off at 4x (the pybullet-camera's most),
#: 0.2 px at 6x, and at 8x no more than the extractor's error on an anti-aliased image (0.15 px here)
SUPERSAMPLING = 8


@pytest.fixture(scope="module")
def world():
    w = World()
    yield w
    w.close()


@pytest.fixture(scope="module")
def extractor():
    return AprilTagFeatureExtractor()


def _corner_errors(world, extractor, target, T_world_cam, supersampling):
    """Detected minus projected corners ``(N, 2)`` px, the ids found, from an image of the world alone."""
    box = target_box(K, T_world_cam, world.tag_outline_world(), SIZE)
    image = render_world(world, K, T_world_cam, SIZE, supersampling=supersampling, box=box)
    found = extractor.extract(Observation(image_size=SIZE, image=image))  # no ids: the pixels alone
    truth = dict(zip(target.ids.tolist(), project_points(K, T_world_cam, target.transformed(T_WORLD_TARGET))))
    return found.xy - np.array([truth[int(i)] for i in found.ids]), found.ids


_turns = st.tuples(*[st.floats(-8.0, 8.0)] * 2, st.floats(-180.0, 180.0))
_shifts = st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.1, 0.1))


@pytest.mark.parametrize("name", list(VIEWS))
@seed(19)
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(turn=_turns, shift=_shifts)
@example(turn=(0.0, 0.0, 0.0), shift=(0.0, 0.0, 0.0))  # edges along the image's rows and columns
def test_rendered_tag_corners_land_where_the_pinhole_projects_the_3d_corners(world, extractor, name, turn, shift):
    target = make_tag_target(name)
    world.place_tags(target, T_WORLD_TARGET)
    T_cam_target = facing_pose(target, VIEWS[name][1], VIEWS[name][0])
    # the camera turned about its own axis and shifted about the view that shows every tagged face
    T_world_cam = T_WORLD_TARGET @ invert_transform(T_cam_target) @ make_transform(euler_xyz_deg(turn), np.array(shift))
    outline = project_points(K, T_world_cam, world.tag_outline_world())
    assert np.all((outline > 0) & (outline < 1000)), "the whole target is in view"
    errors, ids = _corner_errors(world, extractor, target, T_world_cam, SUPERSAMPLING)
    assert sorted(ids.tolist()) == sorted(target.ids.tolist()), "every tag of the target is found, and nothing else"
    norm = np.linalg.norm(errors, axis=1)
    assert norm.max() <= 0.3, f"worst corner {norm.max():.3f} px off the projection"


def test_close_up_the_texture_has_no_offset_from_the_corner_geometry(world, extractor):
    # at 0.3 m a texel of the board is 0.83 px: half a texel off, or a texture turned, would show here
    target = make_tag_target("tag-board")
    world.place_tags(target, T_WORLD_TARGET)
    rng = np.random.default_rng(19)
    errors = []
    for _ in range(3):
        turn = make_transform(euler_xyz_deg([*rng.uniform(-10.0, 10.0, 2), rng.uniform(-180.0, 180.0)]))
        T_world_cam = T_WORLD_TARGET @ invert_transform(facing_pose(target, 0.3)) @ turn
        e, ids = _corner_errors(world, extractor, target, T_world_cam, 4)
        assert sorted(ids.tolist()) == target.ids.tolist()
        errors.append(e)
    errors = np.concatenate(errors)
    assert np.linalg.norm(errors, axis=1).max() < 0.3
    assert np.abs(errors.mean(axis=0)).max() < 0.05, f"mean offset {errors.mean(axis=0)} px"


def test_texture_coordinates_map_texture_pixels_to_the_face_frame():
    face = box_target().faces[1]
    mesh = face_mesh(face)
    height, width = face.texture.shape
    vertices, uvs = np.array(mesh["vertices"]), np.array(mesh["uvs"])
    # front: (u, v) = (x / W, 1 - y / H) for a point (x, y) in texture pixels
    xy = vertices[:4, :2] * face.pixels_per_m
    assert np.allclose(uvs[:4], np.column_stack([xy[:, 0] / width, 1.0 - xy[:, 1] / height]))
    # the back's coordinates all fall in the top-left texel, which is the face's white margin
    assert np.all(np.floor(uvs[4:] * [width, height]) == [0, height - 1]) and face.texture[0, 0] == 255
    normals = np.array(mesh["normals"])
    assert np.allclose(normals[:4], [0, 0, -1]) and np.allclose(normals[4:], [0, 0, 1])


def test_a_target_moved_in_the_world_moves_in_the_image_and_hides_from_behind(world, extractor):
    target = make_tag_target("tag-board")
    world.place_tags(target, T_WORLD_TARGET)
    T_world_cam = T_WORLD_TARGET @ invert_transform(facing_pose(target, 1.0))
    before, _ = _corner_errors(world, extractor, target, T_world_cam, 1)
    assert np.abs(before).max() < 1.0
    # the same target object at a new pose: its bodies move, and so do the pixels
    moved = T_WORLD_TARGET @ make_transform(None, np.array([0.02, 0.0, 0.0]))
    world.place_tags(target, moved)
    image = render_world(world, K, T_world_cam, SIZE)
    found = extractor.extract(Observation(image_size=SIZE, image=image))
    truth = project_points(K, T_world_cam, target.transformed(moved))
    assert np.abs(found.xy - truth[np.searchsorted(target.ids, found.ids)]).max() < 1.0
    assert np.allclose(world.tag_outline_world(), outline_world(target, moved))
    # seen from behind, the board is an opaque white sheet: no tag, mirrored or not
    T_behind = moved @ make_transform(euler_xyz_deg([0.0, 180.0, 0.0]), target.points.mean(0) + [0.0, 0.0, 1.0])
    assert len(extractor.extract(Observation(image_size=SIZE, image=render_world(world, K, T_behind, SIZE))).ids) == 0
    world.place_tags(target, T_WORLD_TARGET)


def test_the_box_around_the_target_draws_the_pixels_of_the_whole_image(world):
    target = make_tag_target("tag-box")
    world.place_tags(target, T_WORLD_TARGET)
    T_world_cam = T_WORLD_TARGET @ invert_transform(facing_pose(target, 0.8, (45.0, 35.0, 0.0)))
    box = target_box(K, T_world_cam, world.tag_outline_world(), SIZE)
    x0, y0, x1, y1 = box
    assert 0 < x0 < x1 < SIZE[0] and 0 < y0 < y1 < SIZE[1]
    whole = render_world(world, K, T_world_cam, SIZE)
    boxed = render_world(world, K, T_world_cam, SIZE, box=box)
    assert np.all(whole[:y0] == 255) and np.all(whole[y1:] == 255)  # nothing of the target outside the box
    assert np.all(whole[:, :x0] == 255) and np.all(whole[:, x1:] == 255)
    # TinyRenderer's rounding differs with the projection: a rim pixel here and there
    assert np.mean(whole != boxed) < 1e-3


def test_replacing_and_swapping_targets_leaves_no_bodies_and_loads_each_texture_once(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the world writes its textures
    w = World()
    try:
        p, client = w.p, w.client
        robot_only = p.getNumBodies(physicsClientId=client)
        board, box = make_tag_target("tag-board"), make_tag_target("tag-box")
        assert w.target_kind is None
        w.place_tags(board, T_WORLD_TARGET)
        assert w.target_kind == "tags" and p.getNumBodies(physicsClientId=client) == robot_only + 1
        assert os.listdir(tmp_path) == [], "the PNG files and their folder are removed once loaded"
        w.place_tags(box, T_WORLD_TARGET)
        assert p.getNumBodies(physicsClientId=client) == robot_only + 3
        points = box.transformed(T_WORLD_TARGET)
        w.place_markers(points, [200] * len(points), 0.01)
        assert w.target_kind == "markers" and p.getNumBodies(physicsClientId=client) == robot_only + len(points)
        for _ in range(2):  # a new scenario in the same process: new target objects, the same images
            w.place_tags(make_tag_target("tag-board"), T_WORLD_TARGET)
            w.place_tags(make_tag_target("tag-box"), T_WORLD_TARGET)
        assert p.getNumBodies(physicsClientId=client) == robot_only + 3
        assert w.textures_loaded == 1 + 3, "each distinct face image is loaded into PyBullet once"
        w.place_tags(make_tag_target("tag-board", first_id=10), T_WORLD_TARGET)
        assert w.textures_loaded == 5
        w.remove_target()
        assert w.target_kind is None and p.getNumBodies(physicsClientId=client) == robot_only
        assert w.tag_outline_world().shape == (0, 3)
        assert os.listdir(tmp_path) == []
    finally:
        w.close()
    assert w.closed
    w.close()  # twice: nothing


def test_markers_replace_tags_in_the_shared_world_and_render_as_before(world, extractor):
    target = make_tag_target("tag-board")
    world.place_tags(target, T_WORLD_TARGET)
    points = target.transformed(T_WORLD_TARGET)[:6]
    world.place_markers(points, [200] * 6, 0.01)
    T_world_cam = T_WORLD_TARGET @ invert_transform(facing_pose(target, 1.0))
    image = render_world(world, K, T_world_cam, SIZE)
    assert len(extractor.extract(Observation(image_size=SIZE, image=image)).ids) == 0, "the tags are gone"
    assert np.count_nonzero(image == 200) > 6 * 100, "the spheres are there"
    world.place_tags(target, T_WORLD_TARGET)
    assert world.target_kind == "tags"


def test_bad_targets_and_poses_are_refused_with_what_was_expected(world):
    with pytest.raises(ValueError, match=r"Unknown tag target 'tag-bord'\. Did you mean 'tag-board'\?"):
        make_tag_target("tag-bord")
    with pytest.raises(ValueError, match="does not take"):
        make_tag_target("tag-board", fold_deg=30.0)
    with pytest.raises(TypeError, match="TagTarget"):
        world.place_tags(np.zeros((4, 3)), T_WORLD_TARGET)
    with pytest.raises(ValueError, match=r"finite \(4, 4\)"):
        world.place_tags(make_tag_target("tag-board"), np.eye(3))
    with pytest.raises(ValueError, match="distance_m"):
        facing_pose(make_tag_target("tag-board"), 0.0)
    assert set(TAG_TARGETS) == {"tag-board", "tag-box", "tag-angled"}
