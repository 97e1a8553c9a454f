"""Lens distortion: OpenCV's model and its inverse, the cameras' camera.distortion, and a servo through a lens."""

import cv2
import numpy as np
import pytest
from hypothesis import assume, event, given, settings
from hypothesis import strategies as st

import uvservo
from uvservo.errors import ConfigError
from uvservo.math.distortion import (
    check_monotonic,
    distort_normalized,
    distort_pixels,
    distortion_jacobian,
    image_corner_radius,
    radial_fold_radius,
    undistort_normalized,
    undistort_pixels,
)
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import euler_xyz_deg, make_transform
from uvservo.sim import Scene

WEBCAM = (-0.25, 0.08, 0.0, 0.0, 0.0)  # a typical webcam lens
COEFFS = st.tuples(
    st.floats(-0.4, 0.4), st.floats(-0.2, 0.2), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(-0.1, 0.1)
)


def _poses(seed: int, n: int) -> list[np.ndarray]:
    """Camera poses about the paper's start: roll anywhere, tilt up to 10 deg, a few decimetres off."""
    rng = np.random.default_rng(seed)
    return [
        make_transform(
            euler_xyz_deg([*rng.uniform(-10, 10, 2), rng.uniform(-180, 180)]),
            [*rng.uniform(-0.25, 0.25, 2), rng.uniform(-0.3, 0.1)],
        )
        for _ in range(n)
    ]


# ------------------------------------------------------------------ the model against OpenCV


@settings(max_examples=200, deadline=None)
@given(
    coeffs=COEFFS,
    f=st.floats(300, 1500),
    centre=st.tuples(st.floats(200, 800), st.floats(200, 800)),
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 20),
)
def test_distorted_projection_is_opencvs(coeffs, f, centre, seed, n):
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(-1.2, 1.2, (n, 2)), np.ones(n)]) * rng.uniform(0.3, 3.0, (n, 1))
    K = intrinsic_matrix(f, *centre)
    ours = distort_pixels(project_points(K, np.eye(4), X), K, coeffs)
    theirs, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, np.array(coeffs))
    np.testing.assert_allclose(ours, theirs[:, 0], rtol=0, atol=1e-9 * f)


@settings(max_examples=200, deadline=None)
@given(coeffs=COEFFS, seed=st.integers(0, 2**32 - 1), n=st.integers(1, 20), reach=st.floats(0.05, 1.0))
def test_undistortion_inverts_the_distortion_as_opencvs_does(coeffs, seed, n, reach):
    """Inside the radius over which the lens is one-to-one, undistortion returns the undistorted points (to
    1e-10), as OpenCV's undistortPoints does wherever its fixed-point iteration converges (with strong
    pincushion far out it does not, and returns a point that does not distort back)."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-reach, reach, (n, 2))
    distorted = distort_normalized(xy, coeffs)
    try:
        check_monotonic(coeffs, 1.05 * float(np.linalg.norm(distorted, axis=1).max()))
    except ValueError:
        assume(False)
    assume(radial_fold_radius(coeffs) > 1.05 * float(np.linalg.norm(xy, axis=1).max()))
    ours = undistort_normalized(distorted, coeffs)
    np.testing.assert_allclose(ours, xy, rtol=0, atol=1e-10)
    K = intrinsic_matrix(800.0, 500.0, 500.0)
    theirs = cv2.undistortPoints(
        (800.0 * distorted + 500.0).reshape(-1, 1, 2),
        K,
        np.array(coeffs),
        None,
        None,
        None,
        (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14),
    )
    converged = np.abs(distort_normalized(theirs[:, 0], coeffs) - distorted).max(axis=1) < 1e-10
    event("OpenCV converged" if converged.all() else "OpenCV did not converge at some points")
    np.testing.assert_allclose(ours[converged], theirs[converged, 0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(undistort_pixels(800.0 * distorted + 500.0, K, coeffs), 800.0 * xy + 500.0, atol=1e-7)


def test_undistorting_every_pixel_of_a_webcam_image_is_opencvs():
    K = intrinsic_matrix(800.0, 500.0, 500.0)
    grid = np.stack(np.meshgrid(np.arange(0.0, 1001.0, 10.0), np.arange(0.0, 1001.0, 10.0)), axis=-1).reshape(-1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    theirs = cv2.undistortPoints(grid.reshape(-1, 1, 2), K, np.array(WEBCAM), None, None, K, criteria)[:, 0]
    ours = undistort_pixels(grid, K, WEBCAM)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-7)
    np.testing.assert_allclose(distort_pixels(ours, K, WEBCAM), grid, rtol=0, atol=1e-9)
    # the corners come from about 1.22 times as far out: barrel distortion shows more than the pinhole
    assert np.linalg.norm(ours[0] - 500.0) / np.linalg.norm(grid[0] - 500.0) == pytest.approx(1.22, abs=0.01)


def test_the_jacobian_is_the_derivative():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-0.8, 0.8, (50, 2))
    coeffs = (-0.3, 0.1, 0.004, -0.006, 0.02)
    h = 1e-6
    numeric = np.stack(
        [(distort_normalized(xy + h * e, coeffs) - distort_normalized(xy - h * e, coeffs)) / (2 * h) for e in np.eye(2)],
        axis=-1,
    )
    np.testing.assert_allclose(distortion_jacobian(xy, coeffs), numeric, atol=1e-8)


def test_zero_distortion_is_the_identity():
    xy = np.random.default_rng(0).uniform(-1, 1, (10, 2))
    assert np.array_equal(undistort_normalized(xy, [0.0] * 5), xy)
    np.testing.assert_array_equal(distort_normalized(xy, [0.0] * 5), xy)


def test_the_fold_radius_and_the_corner_radius():
    assert radial_fold_radius(WEBCAM) == np.inf  # 1 - 0.75 s + 0.4 s^2 has no real root
    assert radial_fold_radius([-0.25, 0, 0, 0, 0]) == pytest.approx(np.sqrt(4 / 3))
    assert radial_fold_radius([0.1, 0.0, 0.01, 0.0, 0.0]) == np.inf
    assert image_corner_radius(intrinsic_matrix(800, 500, 500), 1000, 1000) == pytest.approx(np.hypot(500, 500) / 800)


# ------------------------------------------------------------------ the cameras' setting


@pytest.mark.parametrize("camera", ["pinhole", "rendered", "pybullet-camera"])
def test_the_default_is_no_distortion_and_a_webcam_lens_is_accepted(camera):
    assert uvservo.load("cameras", camera).Config().distortion == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert uvservo.load("cameras", camera).Config(distortion=list(WEBCAM)).distortion == WEBCAM


@pytest.mark.parametrize(
    "value, expected",
    [
        ([-0.25, 0.08, 0, 0], "distortion"),
        ([-0.25, 0.08, 0, 0, 0, 0], "distortion"),
        ([float("nan"), 0, 0, 0, 0], "distortion"),
        ([float("inf"), 0, 0, 0, 0], "distortion"),
        ("webcam", "distortion"),
    ],
)
def test_the_distortion_is_five_finite_numbers(value, expected):
    with pytest.raises(ConfigError, match=expected):
        uvservo.make("cameras", "pinhole", distortion=value)


def test_a_lens_that_folds_inside_the_image_is_rejected_naming_the_radius():
    # 1 - 0.75 r^2 = 0 at r = 1.155, where r (1 - 0.25 r^2) = 0.770 < the corners' 0.884 (f = 800, 1000 x 1000)
    with pytest.raises(ConfigError) as err:
        uvservo.make("cameras", "rendered", distortion=[-0.25, 0, 0, 0, 0])
    text = str(err.value)
    assert "distortion" in text and "not monotonic" in text
    assert "r = 1.155" in text and "0.7698" in text and "0.8839" in text
    assert "Expected a distortion that grows out to the corners" in text
    # the same lens on a narrower view (the corners at 0.44) does not fold inside the image
    uvservo.make("cameras", "rendered", distortion=[-0.25, 0, 0, 0, 0], focal_length_px=1600)


def test_a_tangential_fold_is_rejected():
    with pytest.raises(ConfigError, match="tangential terms the lens folds"):
        uvservo.make("cameras", "pinhole", distortion=[0, 0, 0.6, 0, 0])


# ------------------------------------------------------------------ the zero default, bit-identical


def _rendered_reference(cam, T, scene) -> np.ndarray:
    """The rendered camera's image as drawn before lenses existed: discs at the pinhole projections."""
    c = cam.config
    image = np.zeros((c.image_height_px, c.image_width_px), dtype=np.uint8)
    xy = project_points(cam.K, T, scene.points_world, c.min_depth_m)
    radius = int(round(c.marker_radius_px * 16))
    for (u, v), level in zip(xy, [c.first_level - c.level_step * int(i) for i in scene.ids]):
        if np.isfinite(u) and np.isfinite(v) and -c.marker_radius_px <= u <= 1000 + c.marker_radius_px and -c.marker_radius_px <= v <= 1000 + c.marker_radius_px:
            centre = (int(round((u - 0.5) * 16)), int(round((v - 0.5) * 16)))
            cv2.circle(image, centre, radius, level, thickness=-1, lineType=cv2.LINE_AA, shift=4)
    return image


@pytest.mark.parametrize("seed", [0, 1])
def test_zero_distortion_is_bit_identical(seed):
    scene = Scene(DEFAULT_TARGET_POINTS_M * np.array([3.0, 3.0, 1.0]))  # some points leave the image
    default, zeros = uvservo.make("cameras", "pinhole"), uvservo.make("cameras", "pinhole", distortion=[0, 0, 0, 0, 0])
    r_default, r_zeros = uvservo.make("cameras", "rendered"), uvservo.make("cameras", "rendered", distortion=[0] * 5)
    for T in _poses(seed, 10):
        truth = project_points(default.K, T, scene.points_world, default.config.min_depth_m)
        truth[((truth < 0) | (truth > 1000)).any(axis=1)] = np.nan
        for cam in (default, zeros):
            np.testing.assert_array_equal(cam.render(T, scene).points, truth)
        reference = _rendered_reference(r_default, T, scene)
        for cam in (r_default, r_zeros):
            np.testing.assert_array_equal(cam.render(T, scene).image, reference)


# ------------------------------------------------------------------ the cameras through a lens


@pytest.mark.parametrize("seed", [0, 1])
def test_pinhole_points_are_the_distorted_projection(seed):
    cam = uvservo.make("cameras", "pinhole", distortion=list(WEBCAM))
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    for T in _poses(seed, 10):
        expected = distort_pixels(project_points(cam.K, T, scene.points_world), cam.K, WEBCAM)
        np.testing.assert_array_equal(cam.render(T, scene).points, expected)


def test_a_point_beyond_the_fold_is_missing_not_folded_back():
    # k1 = -0.25 folds at r = 1.155; the polynomial would put the point at r = 2 back on the principal point
    cam = uvservo.make("cameras", "pinhole", distortion=[-0.25, 0, 0, 0, 0], focal_length_px=1600)
    assert np.allclose(distort_normalized([[2.0, 0.0]], [-0.25, 0, 0, 0, 0]), 0.0)
    obs = cam.render(np.eye(4), Scene(np.array([[2.0, 0.0, 1.0], [0.1, 0.0, 1.0]])))
    assert np.isnan(obs.points[0]).all() and np.isfinite(obs.points[1]).all()


def _weighted_centroids(image: np.ndarray, near: np.ndarray, half: int) -> np.ndarray:
    """Intensity-weighted centroids (pixel centres at +0.5) of the windows of ``2 half + 1`` px about ``near``."""
    out = []
    for u, v in near:
        x0, y0 = int(u) - half, int(v) - half
        patch = image[y0 : y0 + 2 * half + 1, x0 : x0 + 2 * half + 1].astype(float)
        yy, xx = np.mgrid[y0 : y0 + 2 * half + 1, x0 : x0 + 2 * half + 1]
        out.append([(patch * xx).sum() / patch.sum() + 0.5, (patch * yy).sum() / patch.sum() + 0.5])
    return np.array(out)


@pytest.mark.parametrize("radius", [2.0, 3.0, 4.0])
def test_the_warped_image_puts_small_blobs_at_the_distorted_projection(radius):
    """The lens's image of a small disc has its intensity centroid where the distorted projection puts the
    point, to a small fraction of a pixel (the warp itself, no detector threshold in between), out to the
    image's borders where the lens shrinks the discs by a third."""
    cam = uvservo.make("cameras", "rendered", distortion=list(WEBCAM), marker_radius_px=radius, level_step=1)
    scene = Scene(DEFAULT_TARGET_POINTS_M * np.array([2.5, 2.5, 1.0]))
    worst, farthest = 0.0, 0.0
    for T in _poses(2, 20):
        truth = distort_pixels(project_points(cam.K, T, scene.points_world), cam.K, WEBCAM)
        seen = ((truth > radius + 5) & (truth < 1000 - radius - 5)).all(axis=1)
        image = cam.render(T, scene).image
        worst = max(worst, np.abs(_weighted_centroids(image, truth[seen], int(radius) + 4) - truth[seen]).max())
        farthest = max(farthest, np.abs(truth[seen] - 500).max())
    assert farthest > 400  # the poses reach the borders
    assert worst < 0.06


def test_the_blobs_found_in_the_warped_image_are_at_the_distorted_projection():
    cam = uvservo.make("cameras", "rendered", distortion=list(WEBCAM))
    blobs = uvservo.make("feature_extractors", "blobs")
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    for T in _poses(3, 20):
        truth = distort_pixels(project_points(cam.K, T, scene.points_world), cam.K, WEBCAM)
        found = blobs.extract(cam.render(T, scene))
        assert not found.missing.any()
        assert list(found.ids) == list(scene.ids)
        assert np.max(np.linalg.norm(found.xy - truth, axis=1)) < 0.1


def test_warping_the_markers_boxes_only_is_warping_the_whole_image():
    """The rendered camera warps only the pixels the lens brings its discs to: the same pixels as the warp of
    the whole canvas, and nothing elsewhere."""
    from uvservo_plugins.cameras._model import lens_warp
    from uvservo_plugins.cameras.rendered import _draw_discs

    cam = uvservo.make("cameras", "rendered", distortion=list(WEBCAM))
    scene = Scene(DEFAULT_TARGET_POINTS_M * np.array([2.5, 2.5, 1.0]))
    warp = lens_warp(cam.K, WEBCAM, 1000, 1000, canvas_scale=2)
    for T in _poses(4, 5):
        canvas = np.zeros(warp.canvas_shape, dtype=np.uint8)
        xy = project_points(cam.K, T, scene.points_world, cam.config.min_depth_m)
        _draw_discs(canvas, xy, [250 - 12 * int(i) for i in scene.ids], 6.0, *warp.canvas[:2], 2)
        np.testing.assert_array_equal(cam.render(T, scene).image, warp.apply(canvas))


def test_the_lens_shows_what_the_pinhole_does_not():
    """Barrel distortion brings points beyond the pinhole image's border into view: the canvas reaches them."""
    plain, lens = uvservo.make("cameras", "rendered"), uvservo.make("cameras", "rendered", distortion=list(WEBCAM))
    blobs = uvservo.make("feature_extractors", "blobs")
    # 520 px right of the principal point: outside the 1000 px pinhole image, 473 px through the lens
    scene = Scene(np.array([[0.65, 0.0, 1.0], [0.0, 0.0, 1.0]]))
    assert blobs.extract(plain.render(np.eye(4), scene)).missing.tolist() == [True, False]
    found = blobs.extract(lens.render(np.eye(4), scene))
    assert not found.missing.any()
    np.testing.assert_allclose(found.xy, distort_pixels([[1020.0, 500.0], [500.0, 500.0]], lens.K, WEBCAM), atol=0.1)


def test_image_noise_comes_after_the_lens_and_is_seeded():
    cam = uvservo.make("cameras", "rendered", distortion=list(WEBCAM), image_noise_std=3.0)
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    images = []
    for _ in range(2):
        cam.reseed(5)
        images.append(cam.render(np.eye(4), scene).image)
    np.testing.assert_array_equal(*images)
    assert np.count_nonzero(images[0][:50, :50]) > 500  # on every pixel, after the warp


# ------------------------------------------------------------------ the servo needs no lens model


def test_the_reference_servo_converges_through_a_webcam_lens():
    """The reference kinematic config (experiment F: 170 deg about and 50 cm along the optical axis) with a
    typical webcam lens (k1 = -0.25, k2 = 0.08): trifocal features on distorted points, no lens model."""
    from pathlib import Path

    config = uvservo.load_config(
        Path(__file__).resolve().parents[1] / "examples" / "configs" / "reference_kinematic.toml",
        ["run.progress=false", "camera.distortion=[-0.25, 0.08, 0, 0, 0]", "run.seed=0"],
    )
    record = uvservo.Pipeline.from_config(config).run()
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 2e-3
    assert record.final_rotation_error_deg < 0.2
    assert not record.points_left_image
