"""pybullet-camera's default region='markers': the centroids of the whole image, and the whole image drawn
whenever the box around the markers cannot be trusted."""

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

import uvservo
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import euler_xyz_deg, make_transform
from uvservo.sim import Scene

SIZE = (1000, 1000)  # the default image, width x height


def _cameras(**params):
    """The default camera, its draws recorded as (width, height), and the same camera drawing the whole image."""
    boxed = uvservo.make("cameras", "pybullet-camera", **params)
    full = uvservo.make("cameras", "pybullet-camera", **{**params, "region": "full"})
    draws = []
    draw = boxed._draw

    def recorded(T, width, height, projection):
        draws.append((width, height))
        return draw(T, width, height, projection)

    boxed._draw = recorded
    return boxed, full, draws


def test_the_default_region_is_the_markers_box_and_full_is_still_there():
    assert uvservo.make("cameras", "pybullet-camera").config.region == "markers"
    assert uvservo.make("cameras", "pybullet-camera", region="full").config.region == "full"


@settings(max_examples=60, deadline=None)
@given(
    tilt=st.tuples(*[st.floats(-15, 15)] * 2),
    roll=st.floats(-180, 180),
    shift=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-0.3, 0.7)),
    supersampling=st.sampled_from([1, 1, 1, 2]),
)
def test_the_default_render_gives_the_centroids_of_the_whole_image(tilt, roll, shift, supersampling):
    """At random poses about the paper's (markers at the borders or out of the image, the target near enough
    to fill most of it), the markers the default render shows are those of the whole image, their centroids
    within 0.05 px; the box is drawn, or the whole image when there is none."""
    boxed, full, draws = _cameras(supersampling=supersampling)
    blobs = uvservo.make("feature_extractors", "blobs")
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    T = make_transform(euler_xyz_deg([*tilt, roll]), list(shift))
    a, b = blobs.extract(full.render(T, scene)), blobs.extract(boxed.render(T, scene))
    assert a.missing.tolist() == b.missing.tolist()
    seen = ~a.missing
    if seen.any():
        assert np.max(np.abs(a.xy[seen] - b.xy[seen])) <= 0.05
    box = boxed._marker_box(T, scene.points_world)
    event("whole image" if box is None else "box")
    event(f"{int(seen.sum())} markers seen")
    k = supersampling
    if box is None:
        assert draws == [(k * SIZE[0], k * SIZE[1])]
    else:
        x0, y0, x1, y1 = box
        assert draws == [(k * (x1 - x0), k * (y1 - y0))]


def _box_points(case: str) -> np.ndarray:
    P = DEFAULT_TARGET_POINTS_M.copy()
    if case == "no marker":
        return np.zeros((0, 3))
    if case == "a marker behind the camera":
        P[2] = [0.05, 0.05, -0.5]
    elif case == "every marker behind the camera":
        P[:, 2] *= -1
    elif case == "a marker across the camera plane":
        P[2] = [0.05, 0.05, 0.005]  # radius 0.01 m: corners at z = -0.005 and 0.015
    elif case == "a marker across the near plane":
        P[2] = [0.05, 0.05, 0.0105]  # corners at 0.0005 and 0.0205, min_depth_m 0.001
    elif case == "the box misses the image":
        P[:, 0] += 3.0  # 2400 px to the right of the image
    elif case == "the box outside the image above it":
        P[:, 1] -= 3.0
    elif case == "the box over half the image":
        P[:, :2] *= 3.5  # the target spans about 0.9 of the image each way
    return P


FALLBACKS = [
    "no marker",
    "a marker behind the camera",
    "every marker behind the camera",
    "a marker across the camera plane",
    "a marker across the near plane",
    "the box misses the image",
    "the box outside the image above it",
    "the box over half the image",
]


@pytest.mark.parametrize("case", FALLBACKS)
def test_a_box_that_cannot_be_trusted_renders_the_whole_image(case):
    boxed, full, draws = _cameras()
    scene = Scene(_box_points(case))
    T = np.eye(4)
    assert boxed._marker_box(T, scene.points_world) is None
    image = boxed.render(T, scene).image
    assert draws == [SIZE]
    np.testing.assert_array_equal(image, full.render(T, scene).image)


def test_the_over_half_case_is_in_the_image():
    """The 'over half' case above is the one it names: every marker seen, the box of their cubes over half."""
    boxed = uvservo.make("cameras", "pybullet-camera")
    blobs = uvservo.make("feature_extractors", "blobs")
    scene = Scene(_box_points("the box over half the image"))
    assert not blobs.extract(boxed.render(np.eye(4), scene)).missing.any()


@pytest.mark.parametrize(
    "T, points",
    [
        (np.eye(4), np.array([[0.0, 0.0, 1.0], [np.nan, 0.0, 1.0]])),
        (np.eye(4), np.array([[0.0, 0.0, 1.0], [np.inf, 0.0, 1.0]])),
        (np.full((4, 4), np.nan), DEFAULT_TARGET_POINTS_M),
        (make_transform(np.eye(3), [np.inf, 0.0, 0.0]), DEFAULT_TARGET_POINTS_M),
    ],
)
def test_a_pose_or_point_that_does_not_project_has_no_box(T, points):
    assert uvservo.make("cameras", "pybullet-camera")._marker_box(T, points) is None


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 6),
    depth=st.sampled_from([(-0.3, 0.05), (0.0, 0.1), (0.3, 2.0), (0.8, 1.3)]),
    spread=st.sampled_from([0.05, 0.3, 1.5]),
)
def test_the_box_is_whole_pixels_in_the_image_over_every_marker_pixel_or_there_is_none(seed, n, depth, spread):
    """Any markers (behind, across the camera plane, near, far, out of the image): either no box, and the
    whole image is drawn, or a box of at least one pixel each way, at most half the image, outside which the
    whole image has no marker pixel."""
    rng = np.random.default_rng(seed)
    boxed, full, draws = _cameras(image_width_px=400, image_height_px=300, focal_length_px=320)
    points = np.column_stack([rng.uniform(-spread, spread, (n, 2)), rng.uniform(*depth, n)])
    scene = Scene(points)
    box = boxed._marker_box(np.eye(4), points)
    event("whole image" if box is None else "box")
    a, b = full.render(np.eye(4), scene).image, boxed.render(np.eye(4), scene).image
    if box is None:
        assert draws == [(400, 300)]
        np.testing.assert_array_equal(a, b)
        return
    x0, y0, x1, y1 = box
    assert all(isinstance(x, int) for x in box)
    assert 0 <= x0 < x1 <= 400 and 0 <= y0 < y1 <= 300
    assert (x1 - x0) * (y1 - y0) <= 0.5 * 400 * 300
    assert draws == [(x1 - x0, y1 - y0)]
    outside = a.copy()
    outside[y0:y1, x0:x1] = 0
    assert not outside.any()
    inside = np.zeros_like(a, dtype=bool)
    inside[y0:y1, x0:x1] = True
    assert not b[~inside].any()
    # TinyRenderer's rounding: a rim pixel or so of a marker drawn otherwise, never a marker more or less
    assert int((a != b).sum()) <= 4 * max(n, 1)


# ------------------------------------------------------------------ through a lens (camera.distortion)

WEBCAM = [-0.25, 0.08, 0.0, 0.0, 0.0]


def test_no_distortion_is_bit_identical():
    """distortion all zero (the default, or given) draws exactly what the camera drew before lenses existed:
    the same draws, the same pixels."""
    default, _, draws = _cameras()
    zeros, _, zero_draws = _cameras(distortion=[0, 0, 0, 0, 0])
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    for T in [np.eye(4), make_transform(euler_xyz_deg([5, -4, 120]), [0.1, -0.05, 0.2])]:
        np.testing.assert_array_equal(default.render(T, scene).image, zeros.render(T, scene).image)
    assert draws == zero_draws and draws[0] != SIZE


@settings(max_examples=12, deadline=None)
@given(
    tilt=st.tuples(*[st.floats(-12, 12)] * 2),
    roll=st.floats(-180, 180),
    shift=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.3, 0.5)),
)
def test_through_a_lens_the_markers_box_gives_the_centroids_of_the_whole_canvas(tilt, roll, shift):
    """With a lens, TinyRenderer draws the box of the ideal image around the markers (on the lens's canvas,
    which reaches beyond the image), or the whole canvas; the warped image's markers are those of the whole
    canvas warped, their centroids within 0.05 px."""
    boxed, full, draws = _cameras(distortion=WEBCAM)
    blobs = uvservo.make("feature_extractors", "blobs")
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    T = make_transform(euler_xyz_deg([*tilt, roll]), list(shift))
    a, b = blobs.extract(full.render(T, scene)), blobs.extract(boxed.render(T, scene))
    assert a.missing.tolist() == b.missing.tolist()
    seen = ~a.missing
    if seen.any():
        assert np.max(np.abs(a.xy[seen] - b.xy[seen])) <= 0.05
    from uvservo_plugins.cameras._model import lens_warp

    canvas = lens_warp(boxed.K, WEBCAM, *SIZE).canvas
    box = boxed._marker_box(T, scene.points_world, canvas)
    event("whole canvas" if box is None else "box")
    if box is None:
        assert draws == [(canvas[2] - canvas[0], canvas[3] - canvas[1])]
    else:
        x0, y0, x1, y1 = box
        assert canvas[0] <= x0 < x1 <= canvas[2] and canvas[1] <= y0 < y1 <= canvas[3]
        assert draws == [(x1 - x0, y1 - y0)]


@pytest.mark.parametrize("supersampling, within_px", [(1, 0.25), (2, 0.12)])
def test_through_a_lens_the_markers_are_at_the_distorted_projection(supersampling, within_px):
    """TinyRenderer's image warped by the lens: the markers at the distorted projection, as close as the
    renderer puts them to the pinhole projection without a lens (0.18 px at 1x, 0.08 px at 2x), including a
    marker beyond the pinhole image's border that the lens brings into view."""
    from uvservo.math.distortion import distort_pixels
    from uvservo.math.projection import project_points

    cam = uvservo.make("cameras", "pybullet-camera", distortion=WEBCAM, supersampling=supersampling)
    blobs = uvservo.make("feature_extractors", "blobs")
    points = np.vstack([DEFAULT_TARGET_POINTS_M, [[0.65, 0.0, 1.0]]])  # 1020 px without the lens, 973 px with it
    scene = Scene(points)
    rng = np.random.default_rng(supersampling)
    poses = [np.eye(4)] + [
        make_transform(euler_xyz_deg([*rng.uniform(-5, 5, 2), rng.uniform(-180, 180)]), [*rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.2, 0.1)])
        for _ in range(3)
    ]
    for i, T in enumerate(poses):
        truth = distort_pixels(project_points(cam.K, T, scene.points_world), cam.K, WEBCAM)
        found = blobs.extract(cam.render(T, scene))
        inside = ((truth > 10) & (truth < 990)).all(axis=1)
        assert not found.missing[inside].any()
        assert np.max(np.linalg.norm(found.xy[inside] - truth[inside], axis=1)) <= within_px
        if i == 0:
            assert inside[-1]


@pytest.mark.parametrize("case", ["no marker", "a marker behind the camera", "the box misses the image"])
def test_through_a_lens_a_box_that_cannot_be_trusted_renders_the_whole_canvas(case):
    from uvservo_plugins.cameras._model import lens_warp

    boxed, full, draws = _cameras(distortion=WEBCAM)
    scene = Scene(_box_points(case))
    x0, y0, x1, y1 = lens_warp(boxed.K, WEBCAM, *SIZE).canvas
    assert boxed._marker_box(np.eye(4), scene.points_world, (x0, y0, x1, y1)) is None
    image = boxed.render(np.eye(4), scene).image
    assert draws == [(x1 - x0, y1 - y0)]
    np.testing.assert_array_equal(image, full.render(np.eye(4), scene).image)
