"""The apriltag extractor against tags rendered through a known pinhole camera, and the tag targets' geometry."""

from __future__ import annotations

import pickle

import cv2
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from uvservo.errors import ConfigError
from uvservo.interfaces import Observation
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.transforms import euler_xyz_deg, invert_transform, make_transform
from uvservo.registry import Registry
from uvservo.testing import check_component
from uvservo_plugins.tags import (
    angled_boards,
    aruco_dictionary,
    box_target,
    corner_ids,
    render_target,
    tag_board,
    tag_cells,
    tag_image,
)
from uvservo_plugins.feature_extractors.apriltag import AprilTagFeatureExtractor, refine_corners_by_lines, undistort_pixels

SIZE = (640, 480)
K = intrinsic_matrix(600.0, 320.0, 240.0)
#: corners of rendered tags are found within this of their projection (measured: 0.15 px at worst, 0.05 px RMS)
TOLERANCE_PX = 0.3


def facing(target_centre, angles_deg, T_centre_target=None) -> np.ndarray:
    """``T_world_target``: the target's centre at ``target_centre``, turned by ``angles_deg`` (xyz Euler); camera at the origin."""
    T = make_transform(euler_xyz_deg(angles_deg), np.asarray(target_centre, float))
    return T if T_centre_target is None else T @ T_centre_target


def board_centred(board) -> np.ndarray:
    w, h = board.faces[0].size_m
    return make_transform(None, np.array([-w / 2, -h / 2, 0.0]))


def observe(target, T_world_target, image=None):
    image = render_target(target, K, np.eye(4), SIZE, T_world_target=T_world_target) if image is None else image
    truth = project_points(K, invert_transform(T_world_target), target.points)
    return Observation(image_size=SIZE, image=image), truth


def inside(xy, margin=8.0) -> bool:
    if not np.all(np.isfinite(xy)):
        return False
    return bool(np.all(xy >= margin) and np.all(xy[:, 0] <= SIZE[0] - margin) and np.all(xy[:, 1] <= SIZE[1] - margin))


# ----------------------------------------------------------------- accuracy over poses


@settings(max_examples=25, deadline=None)
@given(
    tilt_x=st.floats(-40, 40),
    tilt_y=st.floats(-40, 40),
    spin=st.floats(-180, 180),
    depth=st.floats(0.3, 0.7),
    shift=st.tuples(st.floats(-0.06, 0.06), st.floats(-0.05, 0.05)),
)
def test_corners_match_the_projection_within_a_fraction_of_a_pixel(tilt_x, tilt_y, spin, depth, shift):
    board = tag_board(2, 3, tag_size_m=0.03)
    T = facing([shift[0], shift[1], depth], [tilt_x, tilt_y, spin], board_centred(board))
    outline = project_points(K, invert_transform(T), np.vstack([f.outline_face for f in board.faces]))
    assume(inside(outline))
    obs, truth = observe(board, T)
    out = AprilTagFeatureExtractor(tag_ids=tuple(range(6))).extract(obs)
    assert np.array_equal(out.ids, board.ids)
    assert not out.missing.any(), f"tags not found: {sorted(set(out.ids[out.missing] // 4))}"
    error = np.linalg.norm(out.xy - truth, axis=1)
    assert error.max() < TOLERANCE_PX, f"corner errors up to {error.max():.3f} px"


@pytest.mark.parametrize("method, tolerance", [("lines", TOLERANCE_PX), ("subpix", 2.0), ("corner-subpix", 1.0), ("none", 2.5)])
def test_every_refinement_finds_the_corners(method, tolerance):
    board = tag_board(2, 2, tag_size_m=0.04)
    obs, truth = observe(board, facing([0.01, -0.01, 0.45], [20, -25, 10], board_centred(board)))
    out = AprilTagFeatureExtractor(corner_refinement=method).extract(obs)
    assert np.array_equal(out.ids, board.ids) and not out.missing.any()
    assert np.abs(out.xy - truth).max() < tolerance


def test_lines_are_more_accurate_than_the_detectors_refinements():
    board = tag_board(2, 3, tag_size_m=0.03)
    rng = np.random.default_rng(3)
    rms = {}
    cases = []
    for _ in range(4):
        turn = [*rng.uniform(-30, 30, 2), rng.uniform(-180, 180)]
        cases.append(observe(board, facing([0, 0, rng.uniform(0.35, 0.6)], turn, board_centred(board))))
    for method in ("lines", "subpix", "corner-subpix"):
        ex = AprilTagFeatureExtractor(corner_refinement=method, tag_ids=tuple(range(6)))
        errors = np.concatenate([ex.extract(obs).xy - truth for obs, truth in cases])
        rms[method] = float(np.sqrt(np.nanmean(np.sum(errors**2, axis=1))))
    assert rms["lines"] < 0.5 * min(rms["subpix"], rms["corner-subpix"]), rms


def test_blur_and_noise_keep_the_corners_within_a_fraction_of_a_pixel():
    board = tag_board(2, 3, tag_size_m=0.03)
    obs, truth = observe(board, facing([0, 0, 0.45], [25, 15, 30], board_centred(board)))
    rng = np.random.default_rng(11)
    image = cv2.GaussianBlur(obs.image.astype(float), (0, 0), 1.0) + rng.normal(0.0, 4.0, obs.image.shape)
    out = AprilTagFeatureExtractor().extract(Observation(SIZE, image=np.clip(np.rint(image), 0, 255).astype(np.uint8)))
    assert np.array_equal(out.ids, board.ids)
    assert np.abs(out.xy - truth).max() < TOLERANCE_PX


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_line_fit_recovers_corners_from_a_pixel_off(seed):
    board = tag_board(2, 3, tag_size_m=0.03)
    obs, truth = observe(board, facing([0, 0, 0.45], [20, -15, 25], board_centred(board)))
    rng = np.random.default_rng(seed)
    rough = truth.reshape(-1, 4, 2) - 0.5 + rng.uniform(-1.0, 1.0, (6, 4, 2))  # OpenCV's coordinates, a pixel off
    refined, fitted = refine_corners_by_lines(obs.image, rough, cells=8)
    assert fitted.all()
    assert np.abs(refined.reshape(-1, 2) + 0.5 - truth).max() < TOLERANCE_PX


def test_a_tag_whose_sides_cannot_be_fitted_keeps_its_corners():
    blank = np.full((100, 100), 128, np.uint8)
    quad = np.array([[[20.0, 20.0], [60.0, 20.0], [60.0, 60.0], [20.0, 60.0]]])
    refined, fitted = refine_corners_by_lines(blank, quad, cells=8)
    assert not fitted.any() and np.array_equal(refined, quad)


# ----------------------------------------------------------------- ids and missing tags


def test_ids_are_four_per_tag_in_opencvs_corner_order():
    board = tag_board(1, 2, first_id=7)
    assert board.ids.tolist() == [28, 29, 30, 31, 32, 33, 34, 35]
    # corner 0 top-left, 1 top-right, 2 bottom-right, 3 bottom-left, as printed
    c = board.points[:4]
    assert c[0, 0] < c[1, 0] and c[0, 1] == c[1, 1] and c[2, 1] > c[1, 1] and c[3, 0] == c[0, 0]
    obs, truth = observe(board, facing([0, 0, 0.4], [0, 0, 0], board_centred(board)))
    out = AprilTagFeatureExtractor().extract(obs)
    assert out.ids.tolist() == board.ids.tolist()
    assert np.abs(out.xy - truth).max() < TOLERANCE_PX


def test_ids_stay_with_their_tags_when_the_board_turns_upside_down():
    board = tag_board(2, 2, tag_size_m=0.04)
    upright = AprilTagFeatureExtractor().extract(observe(board, facing([0, 0, 0.4], [0, 0, 0], board_centred(board)))[0])
    obs, truth = observe(board, facing([0, 0, 0.4], [0, 0, 180], board_centred(board)))
    turned = AprilTagFeatureExtractor().extract(obs)
    assert turned.ids.tolist() == upright.ids.tolist() == board.ids.tolist()
    assert np.abs(turned.xy - truth).max() < TOLERANCE_PX
    # turned half a revolution, corner 0 is now at the bottom right of its tag
    assert turned.xy[0, 1] > turned.xy[2, 1] and turned.xy[0, 0] > turned.xy[2, 0]


def test_expected_tags_not_seen_are_missing_with_their_ids():
    board = tag_board(2, 3, tag_size_m=0.03)
    T = facing([0, 0, 0.45], [10, -10, 0], board_centred(board))
    obs, truth = observe(board, T)
    image = obs.image.copy()
    # cover tag 4 with grey: it is no longer seen
    quad = truth[16:20]
    cv2.fillConvexPoly(image, np.rint(quad - 0.5).astype(np.int32), 128)
    expected = (0, 4, 5, 99)  # 99: a tag that is not on the board at all
    out = AprilTagFeatureExtractor(tag_ids=expected).extract(Observation(SIZE, image=image))
    assert out.ids.tolist() == corner_ids(expected).tolist()
    assert out.missing.tolist() == [False] * 4 + [True] * 4 + [False] * 4 + [True] * 4
    assert np.isnan(out.xy[out.missing]).all()
    assert np.abs(out.xy[:4] - truth[:4]).max() < TOLERANCE_PX
    assert np.abs(out.xy[8:12] - truth[20:24]).max() < TOLERANCE_PX


def test_a_tag_partly_outside_the_image_is_missing_and_the_others_found():
    board = tag_board(1, 3, tag_size_m=0.05)
    T = facing([0.19, 0, 0.45], [0, 0, 0], board_centred(board))  # the right-hand tag leaves the image
    obs, truth = observe(board, T)
    out = AprilTagFeatureExtractor(tag_ids=(0, 1, 2)).extract(obs)
    seen = ~out.missing
    assert seen[:4].all() and out.missing[8:].all()
    assert np.abs(out.xy[seen] - truth[seen]).max() < TOLERANCE_PX


def test_without_tag_ids_the_observations_ids_or_the_tags_seen_decide():
    board = tag_board(1, 3, tag_size_m=0.04, first_id=2)
    obs, truth = observe(board, facing([0, 0, 0.45], [0, 0, 0], board_centred(board)))
    ex = AprilTagFeatureExtractor()
    assert ex.extract(obs).ids.tolist() == board.ids.tolist()  # every tag seen, by id
    named = Observation(SIZE, image=obs.image, ids=np.array([17, 8, 40]))  # tag 4's corner 1, tag 2's corner 0, tag 10
    out = ex.extract(named)
    assert out.ids.tolist() == [17, 8, 40] and out.missing.tolist() == [False, False, True]
    assert np.abs(out.xy[:2] - truth[[9, 0]]).max() < TOLERANCE_PX
    # the configured tags of those the observation names
    out = AprilTagFeatureExtractor(tag_ids=(4,)).extract(named)
    assert out.ids.tolist() == [17]


def test_a_tag_seen_twice_is_missing_rather_than_guessed():
    board = tag_board(1, 2, tag_size_m=0.04)
    left = render_target(board, K, np.eye(4), SIZE, T_world_target=facing([-0.07, 0, 0.5], [0, 0, 0], board_centred(board)))
    right = render_target(board, K, np.eye(4), SIZE, T_world_target=facing([0.07, 0, 0.5], [0, 0, 0], board_centred(board)))
    image = np.where(np.arange(SIZE[0]) < SIZE[0] // 2, left, right).astype(np.uint8)
    out = AprilTagFeatureExtractor(tag_ids=(0, 1)).extract(Observation(SIZE, image=image))
    # both tags appear twice
    assert out.missing.all()


def test_an_empty_image_gives_no_points_or_all_missing():
    blank = Observation(SIZE, image=np.full((SIZE[1], SIZE[0]), 200, np.uint8))
    assert len(AprilTagFeatureExtractor().extract(blank).ids) == 0
    out = AprilTagFeatureExtractor(tag_ids=(3,)).extract(blank)
    assert out.ids.tolist() == [12, 13, 14, 15] and out.missing.all()


# ----------------------------------------------------------------- non-planar targets


def test_a_box_target_is_found_on_each_face_in_view():
    box = box_target(box_size_m=(0.14, 0.14, 0.14), faces=("front", "right", "top"), tag_size_m=0.045)
    # the box turned to show the camera its front, right and top
    T_world_box = facing([0.0, 0.0, 0.6], [28, 35, 0])
    obs, truth = observe(box, T_world_box)
    out = AprilTagFeatureExtractor(tag_ids=tuple(box.tag_ids)).extract(obs)
    assert np.array_equal(out.ids, box.ids)
    for face in box.faces:
        rows = np.isin(out.ids // 4, face.tag_ids)
        assert not out.missing[rows].any(), f"tags {face.tag_ids} of a face in view were not all found"
    assert np.abs(out.xy - truth).max() < 0.4
    # the points span three planes: no plane fits them
    X = box.points - box.points.mean(axis=0)
    assert np.linalg.svd(X, compute_uv=False)[-1] > 0.05


@settings(max_examples=12, deadline=None)
@given(turn_x=st.floats(-50, 50), turn_y=st.floats(-50, 50), spin=st.floats(-30, 30), depth=st.floats(0.5, 0.7))
def test_a_box_target_is_found_on_every_face_seen_within_55_degrees_of_head_on(turn_x, turn_y, spin, depth):
    box = box_target(box_size_m=(0.14, 0.14, 0.14), faces=("front", "right", "top"), tag_size_m=0.045)
    T = facing([0.0, 0.0, depth], [turn_x, turn_y, spin])
    cos_view = []  # of each face: 1 seen head-on, 0 edge-on, negative from behind
    for face in box.faces:
        T_cam_face = T @ face.T_target_face
        centre = T_cam_face[:3, :3] @ np.r_[np.array(face.size_m) / 2, 0.0] + T_cam_face[:3, 3]
        cos_view.append(float(T_cam_face[:3, 2] @ centre) / np.linalg.norm(centre))
    assume(max(cos_view) > np.cos(np.radians(55)))
    obs, truth = observe(box, T)
    assume(inside(truth[np.isfinite(truth).all(axis=1)], margin=4.0))
    out = AprilTagFeatureExtractor(tag_ids=tuple(box.tag_ids)).extract(obs)
    for face, cos in zip(box.faces, cos_view):
        rows = np.isin(out.ids // 4, face.tag_ids)
        if cos > np.cos(np.radians(55)):
            assert not out.missing[rows].any(), f"face seen {np.degrees(np.arccos(cos)):.0f} deg off head-on: tags missing"
        elif cos <= 0:
            assert out.missing[rows].all()  # seen from behind: not there
    # whatever is reported, faces seen steeply too, is where the projection is
    seen = ~out.missing
    assert np.abs(out.xy[seen] - truth[seen]).max() < 0.5


@pytest.mark.parametrize("turn", [(16, 13, 0), (0, 15, 7), (17, 12, 1), (16, 7, 0)])
def test_tags_seen_nearly_edge_on_are_missing_rather_than_pixels_off(turn):
    box = box_target(box_size_m=(0.14, 0.14, 0.14), faces=("front", "right", "top"), tag_size_m=0.045)
    obs, truth = observe(box, facing([0.0, 0.0, 0.5], turn))
    out = AprilTagFeatureExtractor(tag_ids=tuple(box.tag_ids)).extract(obs)
    seen = ~out.missing
    assert not out.missing[:16].any()  # the front, seen nearly head-on
    assert np.abs(out.xy[seen] - truth[seen]).max() < 0.5
    # the detector's own corners of the steeply seen tags are up to pixels off
    rough = AprilTagFeatureExtractor(tag_ids=tuple(box.tag_ids), corner_refinement="subpix").extract(obs)
    assert np.nanmax(np.abs(rough.xy - truth)) > 0.5


def test_box_faces_out_of_view_are_missing():
    box = box_target(faces=("front", "back"), rows=1, cols=1)
    obs, truth = observe(box, facing([0, 0, 0.6], [0, 10, 0]))
    out = AprilTagFeatureExtractor(tag_ids=(0, 1)).extract(obs)
    assert out.missing.tolist() == [False] * 4 + [True] * 4
    assert np.abs(out.xy[:4] - truth[:4]).max() < TOLERANCE_PX


def test_angled_boards_are_found_on_both_boards():
    target = angled_boards(fold_deg=60, tag_size_m=0.04)
    right = target.faces[1]
    hinge, outer = right.T_target_face[:3, 3], right.T_target_face[:3, :3] @ [right.size_m[0], 0, 0]
    assert hinge[2] == 0.0 and outer[2] > 0.05  # the outer edges lie behind the hinge, seen from -z
    obs, truth = observe(target, facing([0, -0.04, 0.55], [0, 0, 0]))
    out = AprilTagFeatureExtractor(tag_ids=tuple(target.tag_ids)).extract(obs)
    assert not out.missing.any()
    assert np.abs(out.xy - truth).max() < 0.4


# ----------------------------------------------------------------- targets


def test_box_faces_face_outward_and_their_corners_lie_on_the_box():
    size = np.array([0.2, 0.16, 0.12])
    every = ("front", "back", "left", "right", "top", "bottom")
    box = box_target(box_size_m=tuple(size), faces=every, rows=1, cols=1, tag_size_m=0.05)
    for face in box.faces:
        inward = face.T_target_face[:3, 2]
        centre = face.T_target_face[:3, :3] @ np.r_[np.array(face.size_m) / 2, 0.0] + face.T_target_face[:3, 3]
        assert centre @ inward < 0  # the face's centre lies opposite its inward axis: it faces out
        assert np.allclose(np.abs(centre), np.abs(inward) * size / 2, rtol=0, atol=1e-12)
        assert np.allclose(np.sort(face.size_m), np.sort(size[np.abs(inward) == 0]), rtol=0, atol=1.0 / face.pixels_per_m)
        assert np.isclose(np.linalg.det(face.T_target_face[:3, :3]), 1.0)
    assert np.all(np.abs(box.points) <= size / 2 + 1e-12)
    assert np.allclose(np.abs(box.points).max(axis=0), size / 2)  # the tags lie on the faces
    assert np.array_equal(box.ids, corner_ids(range(6)))


def test_a_board_texture_shows_its_tags_where_its_corners_say():
    board = tag_board(2, 2, tag_size_m=0.04, pixels_per_cell=8)
    face = board.faces[0]
    detector = cv2.aruco.ArucoDetector(aruco_dictionary(board.dictionary), cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(face.texture)
    found = {int(i): c.reshape(4, 2) + 0.5 for c, i in zip(corners, ids.ravel())}
    assert sorted(found) == [0, 1, 2, 3]
    # printed at its resolution, the tags have their size: 8 px a cell, 8 cells in 4 cm
    assert face.dots_per_inch == pytest.approx(8 * 8 / 0.04 * 0.0254)
    for t in range(4):
        assert np.abs(found[t] - face.corners_face[4 * t : 4 * t + 4, :2] * face.pixels_per_m).max() < 1.0


def test_tag_image_has_a_quiet_zone_and_the_requested_size():
    image = tag_image(5, pixels_per_cell=4, quiet_zone_cells=2)
    cells = tag_cells()
    assert cells == 8 and image.shape == ((cells + 4) * 4, (cells + 4) * 4)
    assert (image[:8] == 255).all() and (image[:, -8:] == 255).all()
    assert (image[8, 8:-8] == 0).all()  # the black border
    with pytest.raises(ValueError, match="outside the dictionary"):
        tag_image(587)


def test_targets_refuse_bad_geometry():
    with pytest.raises(ValueError, match="quiet zone"):
        tag_board(tag_size_m=0.04, gap_m=0.001)
    with pytest.raises(ValueError, match="need a face of"):
        box_target(box_size_m=(0.05, 0.05, 0.05), tag_size_m=0.04)
    with pytest.raises(ValueError, match="faces must be"):
        box_target(faces=("front", "side"))
    with pytest.raises(ValueError, match="fold_deg"):
        angled_boards(fold_deg=180)


# ----------------------------------------------------------------- dictionaries


def test_another_dictionary_is_selected_by_name():
    board = tag_board(1, 2, tag_size_m=0.04, dictionary="DICT_4X4_50", first_id=10)
    obs, truth = observe(board, facing([0, 0, 0.4], [15, 10, 5], board_centred(board)))
    out = AprilTagFeatureExtractor(dictionary="DICT_4X4_50").extract(obs)
    assert out.ids.tolist() == board.ids.tolist()
    assert np.abs(out.xy - truth).max() < TOLERANCE_PX
    assert len(AprilTagFeatureExtractor().extract(obs).ids) == 0  # no 36h11 tag among them


def test_an_unknown_dictionary_gets_a_suggestion():
    with pytest.raises(ConfigError, match=r"Unknown tag dictionary 'DICT_APRILTAG_36h1'\. Did you mean 'DICT_APRILTAG_36h11'"):
        AprilTagFeatureExtractor(dictionary="DICT_APRILTAG_36h1")
    with pytest.raises(ConfigError, match="not in DICT_4X4_50, whose ids are 0..49"):
        AprilTagFeatureExtractor(dictionary="DICT_4X4_50", tag_ids=(50,))


# ----------------------------------------------------------------- images


@pytest.mark.parametrize(
    "image, message",
    [
        (None, "needs an observation with an image"),
        (np.zeros((480, 640), np.float32), "expects a uint8 image, got dtype float32"),
        (np.zeros((480, 640), np.uint16), "expects a uint8 image, got dtype uint16"),
        (np.zeros((480, 640, 4), np.uint8), r"grey \(H, W\) or RGB \(H, W, 3\) image, got shape \(480, 640, 4\)"),
        (np.zeros(640, np.uint8), r"got shape \(640,\)"),
        (np.zeros((4, 4), np.uint8), "too small"),
    ],
)
def test_wrong_images_are_clear_errors(image, message):
    with pytest.raises(ValueError, match=message):
        AprilTagFeatureExtractor().extract(Observation(SIZE, image=image, points=np.zeros((1, 2)), ids=np.array([0])))


def test_rgb_and_single_channel_images_give_the_grey_images_points():
    board = tag_board(1, 2)
    obs, _ = observe(board, facing([0, 0, 0.4], [10, 0, 0], board_centred(board)))
    ex = AprilTagFeatureExtractor()
    grey = ex.extract(obs).xy
    rgb = ex.extract(Observation(SIZE, image=np.repeat(obs.image[..., None], 3, axis=2))).xy
    single = ex.extract(Observation(SIZE, image=obs.image[..., None])).xy
    assert np.allclose(rgb, grey) and np.allclose(single, grey)


# ----------------------------------------------------------------- undistortion (calibration assumed)


def test_undistortion_gives_the_ideal_pinholes_corners():
    dist = np.array([-0.25, 0.08, 0.0, 0.0, 0.0])
    K_cv = K.copy()
    K_cv[:2, 2] -= 0.5  # OpenCV's pixel centres are at integers
    board = tag_board(2, 3, tag_size_m=0.04)
    T = facing([0.1, 0.06, 0.42], [15, -20, 5], board_centred(board))  # toward the image's corner, where the lens bends most
    ideal = render_target(board, K, np.eye(4), SIZE, T_world_target=T)
    # the image through the lens: each distorted pixel shows the ideal image where it undistorts to
    grid = np.stack(np.meshgrid(np.arange(SIZE[0]), np.arange(SIZE[1])), -1).reshape(-1, 2)
    source = undistort_pixels(grid, K_cv, dist).reshape(SIZE[1], SIZE[0], 2).astype(np.float32)
    # the inverse is exact: the lens maps these back onto the pixel grid
    rays = np.column_stack([source.reshape(-1, 2), np.ones(grid.shape[0])]) @ np.linalg.inv(K_cv).T
    back, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K_cv, dist)
    assert np.abs(back.reshape(-1, 2) - grid).max() < 1e-3  # float32 maps
    lens = cv2.remap(ideal, source[..., 0], source[..., 1], cv2.INTER_LINEAR, borderValue=128)
    T_cam_target = invert_transform(np.eye(4)) @ T
    rvec, _ = cv2.Rodrigues(T_cam_target[:3, :3])
    distorted, _ = cv2.projectPoints(board.points, rvec, T_cam_target[:3, 3], K_cv, dist)
    distorted = distorted.reshape(-1, 2) + 0.5
    ideal_truth = project_points(K, invert_transform(T), board.points)
    assert np.abs(distorted - ideal_truth).max() > 4.0  # the lens moves the corners by pixels

    raw = AprilTagFeatureExtractor().extract(Observation(SIZE, image=lens))
    assert np.abs(raw.xy - distorted).max() < 0.5
    calibration = {"camera_matrix": K_cv.tolist(), "distortion": dist.tolist()}
    undistorted = AprilTagFeatureExtractor(undistort=calibration).extract(Observation(SIZE, image=lens))
    assert np.array_equal(undistorted.ids, board.ids)
    assert np.abs(undistorted.xy - ideal_truth).max() < 0.5


def test_undistortion_is_declared_as_calibration():
    fields = AprilTagFeatureExtractor.Config.model_fields
    assert "calibration assumed" in fields["undistort"].description
    from uvservo_plugins.feature_extractors.apriltag import UndistortConfig

    for name, field in UndistortConfig.model_fields.items():
        assert "calibration assumed" in field.description, name
    with pytest.raises(ConfigError, match="4, 5, 8, 12 or 14 distortion coefficients"):
        AprilTagFeatureExtractor(undistort={"camera_matrix": K.tolist(), "distortion": [0.1, 0.2, 0.3]})


# ----------------------------------------------------------------- component


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"tag_ids": (1, 2), "dictionary": "DICT_4X4_50"},
        {"corner_refinement": "corner-subpix"},
        {"undistort": {"camera_matrix": [[600, 0, 320], [0, 600, 240], [0, 0, 1]], "distortion": [-0.25, 0.08, 0, 0, 0]}},
    ],
)
def test_conformance(params):
    check_component("feature_extractors", (AprilTagFeatureExtractor, params))


def test_made_by_name_through_the_registry_and_pickled():
    registry = Registry(entry_points=lambda group: [])
    registry.register("feature_extractors", "apriltag", AprilTagFeatureExtractor)
    ex = registry.make("feature_extractors", "apriltag", tag_ids=[0, 1])
    board = tag_board(1, 2)
    obs, truth = observe(board, facing([0, 0, 0.4], [0, 0, 0], board_centred(board)))
    first = ex.extract(obs)
    again = pickle.loads(pickle.dumps(ex)).extract(obs)
    assert np.array_equal(first.xy, again.xy) and np.abs(first.xy - truth).max() < TOLERANCE_PX


def test_the_print_files_of_a_target_hold_its_tags_at_the_size_they_say(tmp_path):
    from uvservo_plugins.tags import box_target, write_print_files

    target = box_target()
    paths = write_print_files(target, tmp_path)
    assert [p.name for p in paths][-1] == "print.txt" and len(paths) == len(target.faces) + 1
    text = (tmp_path / "print.txt").read_text()
    for face, path in zip(target.faces, paths):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        assert image is not None and image.shape == face.texture.shape
        seen = AprilTagFeatureExtractor().extract(Observation(image_size=image.shape[::-1], image=image))
        found = sorted({int(i) // 4 for i, gone in zip(seen.ids, seen.missing) if not gone})
        assert found == sorted(int(t) for t in face.tag_ids), path.name
        assert f"{path.name}: print at {face.dots_per_inch:.2f} dpi" in text
