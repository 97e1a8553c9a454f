"""Every estimator and constructor rejects bad input with a DegenerateGeometryError naming the reason."""

import numpy as np
import pytest
from geometry_helpers import random_points

from uvservo.errors import DegenerateGeometryError
from uvservo.estimation import rls_update
from uvservo.geometry import (
    fundamental_eight_point,
    fundamental_epipoles,
    fundamental_from_cameras,
    fundamental_robust,
    homography_from_cameras,
    homography_from_fundamental,
    homography_robust,
    normalize_tensor,
    resect_camera,
    transfer_points,
    triangulate_points,
    trifocal_algebraic,
    trifocal_epipoles,
    trifocal_from_cameras,
    trifocal_from_fundamental,
    trifocal_linear,
    trifocal_ransac,
    trifocal_six_point,
    vector_to_tensor,
)
from uvservo.geometry.synthetic import camera_views, path_views

CAMS = list(path_views("D", 0.5)[0])
X20 = random_points(np.random.default_rng(31), 20)
V20 = camera_views(CAMS, X20)

THREE_VIEW = {
    "six_point": (trifocal_six_point, 6),
    "linear": (trifocal_linear, 7),
    "algebraic": (trifocal_algebraic, 7),
    "ransac": (lambda a, b, c: trifocal_ransac(a, b, c, seed=0), 6),
}
TWO_VIEW = {
    "eight_point": (fundamental_eight_point, 8),
    "fundamental_robust": (fundamental_robust, 8),
    "homography_robust": (homography_robust, 4),
}


def three(n):
    return [x[:n].copy() for x in V20]


@pytest.mark.parametrize("name", THREE_VIEW)
def test_three_view_too_few_points(name):
    f, n = THREE_VIEW[name]
    with pytest.raises(DegenerateGeometryError, match="at least|exactly"):
        f(*three(n - 1))


def test_six_point_takes_exactly_six():
    with pytest.raises(DegenerateGeometryError, match="exactly 6"):
        trifocal_six_point(*three(7))


@pytest.mark.parametrize("name", THREE_VIEW)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_three_view_non_finite(name, bad):
    f, n = THREE_VIEW[name]
    xs = three(max(n, 8) if name != "six_point" else 6)
    xs[1][2, 0] = bad
    with pytest.raises(DegenerateGeometryError, match="NaN or inf"):
        f(*xs)


@pytest.mark.parametrize("name", THREE_VIEW)
def test_three_view_duplicates(name):
    f, n = THREE_VIEW[name]
    xs = three(6 if name == "six_point" else 10)
    xs[2][4] = xs[2][1]
    with pytest.raises(DegenerateGeometryError, match="duplicate"):
        f(*xs)


@pytest.mark.parametrize("name", THREE_VIEW)
def test_three_view_collinear(name):
    f, n = THREE_VIEW[name]
    xs = three(6 if name == "six_point" else 10)
    t = np.linspace(0, 1, len(xs[0]))
    xs[1] = np.column_stack([100 + 300 * t, 200 + 150 * t])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        f(*xs)


def test_six_point_no_basis_in_general_position():
    # four of six points collinear in view 3: every basis split has a collinear triple
    xs = three(6)
    t = np.array([0.0, 0.3, 0.6, 1.0])
    xs[2][:4] = np.column_stack([100 + 300 * t, 200 + 150 * t])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        trifocal_six_point(*xs)


@pytest.mark.parametrize("name", THREE_VIEW)
def test_three_view_mismatched_shapes(name):
    f, n = THREE_VIEW[name]
    xs = three(8)
    with pytest.raises(DegenerateGeometryError, match="same number"):
        f(xs[0], xs[1][:7], xs[2])
    with pytest.raises(DegenerateGeometryError, match=r"\(N, 2\)"):
        f(xs[0][:, :1], xs[1], xs[2])


def test_six_point_coincident_views():
    xs = three(6)
    with pytest.raises(DegenerateGeometryError, match="identical|coincident"):
        trifocal_six_point(xs[0], xs[2], xs[2])


def test_linear_rank_deficient_repeated_view_with_seven_points():
    xs = three(7)
    with pytest.raises(DegenerateGeometryError, match="do not determine"):
        trifocal_linear(xs[0], xs[2], xs[2])


def test_ransac_bad_parameters_and_no_consensus():
    xs = three(10)
    with pytest.raises(DegenerateGeometryError, match="threshold_px"):
        trifocal_ransac(*xs, threshold_px=0.0)
    with pytest.raises(DegenerateGeometryError, match="confidence"):
        trifocal_ransac(*xs, confidence=1.0)
    rng = np.random.default_rng(32)
    junk = [rng.uniform(0, 1000, size=(10, 2)) for _ in range(3)]
    with pytest.raises(DegenerateGeometryError, match="no tensor with at least 7 inliers"):
        trifocal_ransac(*junk, threshold_px=1e-6, max_iterations=50, seed=0)


@pytest.mark.parametrize("name", TWO_VIEW)
def test_two_view_bad_points(name):
    f, n = TWO_VIEW[name]
    a, b = V20[0][:12].copy(), V20[1][:12].copy()
    with pytest.raises(DegenerateGeometryError, match="at least"):
        f(a[: n - 1], b[: n - 1])
    with pytest.raises(DegenerateGeometryError, match="same number"):
        f(a, b[:-1])
    bad = b.copy()
    bad[0, 1] = np.nan
    with pytest.raises(DegenerateGeometryError, match="NaN or inf"):
        f(a, bad)
    dup = b.copy()
    dup[3] = dup[5]
    with pytest.raises(DegenerateGeometryError, match="duplicate"):
        f(a, dup)


@pytest.mark.parametrize("f", [fundamental_eight_point, fundamental_robust])
def test_fundamental_collinear(f):
    a = V20[0][:10]
    t = np.linspace(0, 1, 10)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        f(a, np.column_stack([100 + 300 * t, 200 + 150 * t]))


def test_cameras_bad():
    Pi, Pc, Pd = CAMS
    with pytest.raises(DegenerateGeometryError, match="shape"):
        trifocal_from_cameras(Pi[:, :3], Pc, Pd)
    with pytest.raises(DegenerateGeometryError, match="rank 3"):
        trifocal_from_cameras(np.zeros((3, 4)) + np.outer([1, 2, 3], [1, 0, 0, 1]), Pc, Pd)
    with pytest.raises(DegenerateGeometryError, match="NaN or inf"):
        trifocal_from_cameras(Pi * np.nan, Pc, Pd)
    with pytest.raises(DegenerateGeometryError, match="coincident"):
        trifocal_from_cameras(Pi, 3.0 * Pi, Pd)
    with pytest.raises(DegenerateGeometryError, match="coincident"):
        fundamental_from_cameras(Pd, -Pd)
    with pytest.raises(DegenerateGeometryError, match="all zeros"):
        triangulate_points([Pi, np.zeros((3, 4))], V20[:2])


def test_tensor_and_matrix_bad():
    with pytest.raises(DegenerateGeometryError, match="all zeros"):
        normalize_tensor(np.zeros((3, 3, 3)))
    with pytest.raises(DegenerateGeometryError, match="shape"):
        normalize_tensor(np.ones((3, 9)))
    with pytest.raises(DegenerateGeometryError, match="NaN or inf"):
        normalize_tensor(np.full((3, 3, 3), np.nan))
    with pytest.raises(DegenerateGeometryError, match=r"\(27,\)"):
        vector_to_tensor(np.ones(26))
    with pytest.raises(DegenerateGeometryError, match="rank 2"):
        trifocal_from_fundamental(np.outer([1, 2, 3], [1, 0, 1]) + 0.0)
    with pytest.raises(DegenerateGeometryError, match="rank 2"):
        fundamental_epipoles(np.outer([1.0, 2, 3], [1, 0, 1]))
    with pytest.raises(DegenerateGeometryError, match="non-zero"):
        trifocal_from_fundamental(np.zeros((3, 3)))


def test_transfer_bad():
    T = trifocal_from_cameras(*CAMS)
    with pytest.raises(DegenerateGeometryError, match="same number"):
        transfer_points(T, V20[0], V20[1][:5])
    with pytest.raises(DegenerateGeometryError, match="all zeros"):
        transfer_points(np.zeros((3, 3, 3)), V20[0], V20[1])


def test_homography_bad():
    Pi, Pc, _ = CAMS
    F = fundamental_from_cameras(Pi, Pc)
    with pytest.raises(DegenerateGeometryError, match="centre of P1"):
        homography_from_cameras(Pi, Pc, np.array([1.0, 0.0, 0.0, 0.0]))  # plane x = 0 contains C1
    t = np.linspace(0, 1, 3)[:, None]
    line = 100 + 300 * np.hstack([t, t])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        homography_from_fundamental(F, line, V20[1][:3])
    with pytest.raises(DegenerateGeometryError, match="exactly 3"):
        homography_from_fundamental(F, V20[0][:4], V20[1][:4])
    with pytest.raises(DegenerateGeometryError, match="Unknown homography method"):
        homography_robust(V20[0], V20[1], method="magic")


def test_resection_bad():
    with pytest.raises(DegenerateGeometryError, match="at least 6"):
        resect_camera(X20[:5], V20[0][:5])
    Xp = X20.copy()
    Xp[:, 2] = 1.0  # coplanar
    with pytest.raises(DegenerateGeometryError, match="coplanar"):
        resect_camera(Xp[:6], camera_views(CAMS, Xp)[1][:6])


def test_a_bad_matrix_gets_the_same_message_in_geometry_and_estimation():
    # one check underneath: geometry raises DegenerateGeometryError, estimation ValueError (its base)
    with pytest.raises(DegenerateGeometryError, match=r"^T must have shape \(3, 3, 3\), got \(3, 9\)$"):
        trifocal_epipoles(np.ones((3, 9)))
    with pytest.raises(ValueError, match=r"^rls_update: P must have shape \(2, 2\), got \(3, 3\)$") as err:
        rls_update(np.ones((2, 2)), np.eye(3), np.ones(2), np.ones(2), 0.9)
    assert type(err.value) is ValueError
    with pytest.raises(DegenerateGeometryError, match=r"^T must be finite; it contains NaN or inf entries$"):
        trifocal_epipoles(np.full((3, 3, 3), np.nan))
    with pytest.raises(ValueError, match=r"^rls_update: P must be finite; it contains NaN or inf entries$"):
        rls_update(np.ones((2, 2)), np.full((2, 2), np.inf), np.ones(2), np.ones(2), 0.9)


ESTIMATORS = {**THREE_VIEW, **TWO_VIEW}


@pytest.mark.parametrize("name", ESTIMATORS)
@pytest.mark.parametrize("bad", ["text", "numeric text", "ragged"])
def test_estimators_non_numeric_input_is_named(name, bad):
    f, n = ESTIMATORS[name]
    n = 6 if name == "six_point" else max(n, 8)
    views = [x[:n].copy() for x in V20[: 3 if name in THREE_VIEW else 2]]
    if bad == "text":
        views[0] = np.full((n, 2), "a")
    elif bad == "numeric text":
        # numpy would parse "1.5" as a number: a string is never a pixel coordinate
        views[0] = views[0].astype(str)
    else:
        views[0] = [[1.0, 2.0]] * (n - 1) + [[1.0]]
    with pytest.raises(DegenerateGeometryError, match=r"^x1 must be an \(N, 2\) array of pixel coordinates"):
        f(*views)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_estimators_huge_coordinates_are_named(name):
    f, n = ESTIMATORS[name]
    views = [x[: 6 if name == "six_point" else 10] * 1e150 for x in V20[: 3 if name in THREE_VIEW else 2]]
    with pytest.raises(DegenerateGeometryError, match="magnitude at most"):
        f(*views)


def test_ransac_large_but_admissible_coordinates_do_not_crash():
    xs = [x[:10] * 1e12 for x in V20]
    try:
        trifocal_ransac(*xs, threshold_px=1e12, seed=0)
    except DegenerateGeometryError:
        pass


def test_a_bad_matrix_of_text_is_named():
    with pytest.raises(DegenerateGeometryError, match=r"^trifocal tensor must be an array of shape \(3, 3, 3\); got an array of dtype"):
        normalize_tensor(np.full((3, 3, 3), "x"))


def test_fundamental_robust_planar_scene():
    Xp = X20.copy()
    Xp[:, 2] = 1.1
    views = camera_views(CAMS, Xp)
    with pytest.raises(DegenerateGeometryError, match="planar scene or pure rotation"):
        fundamental_robust(views[0], views[1])


def test_fundamental_robust_pure_rotation():
    from uvservo.geometry.synthetic import pinhole_camera
    from scipy.spatial.transform import Rotation

    P1 = pinhole_camera(np.eye(3), np.zeros(3))
    P2 = pinhole_camera(Rotation.from_rotvec([0.05, -0.1, 0.2]).as_matrix(), np.zeros(3))
    views = camera_views([P1, P2], X20)
    with pytest.raises(DegenerateGeometryError, match="planar scene or pure rotation"):
        fundamental_robust(views[0], views[1])


def test_fundamental_robust_general_scene_still_works():
    F, inliers = fundamental_robust(V20[0], V20[1])
    assert inliers.all()
    h1 = np.column_stack([V20[0], np.ones(20)])
    h2 = np.column_stack([V20[1], np.ones(20)])
    lines = h1 @ F.T
    d = np.abs((h2 * lines).sum(axis=1)) / np.linalg.norm(lines[:, :2], axis=1)
    assert d.max() < 1e-3


@pytest.mark.parametrize("method", ["magsac", "ransac", "lmeds", "all"])
def test_homography_robust_collinear(method):
    t = np.linspace(0, 1, 10)
    line = np.column_stack([100 + 300 * t, 200 + 150 * t])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        homography_robust(line, 1.1 * line + 5, method=method)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        homography_robust(V20[0][:10], line, method=method)
