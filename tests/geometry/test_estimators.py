"""Linear, algebraic and RANSAC trifocal estimation; F and H; reconstruction."""

import numpy as np
import pytest
from geometry_helpers import random_points, tensor_distance

from uvservo.errors import DegenerateGeometryError
from uvservo.geometry import (
    camera_centre,
    fundamental_eight_point,
    fundamental_epipoles,
    fundamental_from_cameras,
    fundamental_robust,
    homography_from_cameras,
    homography_from_fundamental,
    homography_robust,
    is_valid_trifocal,
    resect_camera,
    transfer_error,
    triangulate_points,
    trifocal_algebraic,
    trifocal_from_cameras,
    trifocal_from_fundamental,
    trifocal_linear,
    trifocal_ransac,
    trifocal_refine,
)
from uvservo.geometry.synthetic import PAPER_POINTS, camera_views, path_views


@pytest.fixture
def scene():
    rng = np.random.default_rng(21)
    Ps = list(path_views("D", 0.5)[0])
    X = random_points(rng, 20)
    return Ps, X, camera_views(Ps, X), trifocal_from_cameras(*Ps)


@pytest.mark.parametrize("method", [trifocal_linear, trifocal_algebraic])
@pytest.mark.parametrize("n", [7, 8, 20])
def test_linear_methods_recover_true_tensor(scene, method, n):
    _, _, xs, T = scene
    assert tensor_distance(method(*[x[:n] for x in xs]), T) < 1e-8


def test_algebraic_is_valid_with_noise_where_linear_is_not(scene):
    _, _, xs, T = scene
    rng = np.random.default_rng(22)
    noisy = [x + rng.normal(scale=1.0, size=x.shape) for x in xs]
    Tl, Ta = trifocal_linear(*noisy), trifocal_algebraic(*noisy)
    assert not is_valid_trifocal(Tl, tol=1e-6)
    assert is_valid_trifocal(Ta)
    assert np.median(transfer_error(Ta, *xs)) < 1.5 * np.median(transfer_error(Tl, *xs))


def test_ransac_noise_free_recovers_tensor_and_inliers(scene):
    _, _, xs, T = scene
    rng = np.random.default_rng(23)
    outliers = rng.choice(20, 6, replace=False)  # 30 %
    xo = [x.copy() for x in xs]
    for v in range(3):
        xo[v][outliers] = rng.uniform(0, 1000, size=(6, 2))
    Tr, inl = trifocal_ransac(*xo, threshold_px=1.0, seed=1)
    expected = np.ones(20, bool)
    expected[outliers] = False
    np.testing.assert_array_equal(inl, expected)
    assert tensor_distance(Tr, T) < 1e-8
    Tr2, inl2 = trifocal_ransac(*xo, threshold_px=1.0, seed=np.random.default_rng(1))
    np.testing.assert_array_equal(Tr, Tr2)  # deterministic in its seed
    np.testing.assert_array_equal(inl, inl2)


def test_ransac_with_noise_finds_outliers_and_a_valid_tensor(scene):
    _, _, xs, T = scene
    rng = np.random.default_rng(24)
    outliers = rng.choice(20, 6, replace=False)
    xo = [x + rng.normal(scale=0.5, size=x.shape) for x in xs]
    xo[2][outliers] += rng.uniform(40, 80, size=(6, 2)) * rng.choice([-1, 1], size=(6, 2))
    Tr, inl = trifocal_ransac(*xo, threshold_px=5.0, seed=2)
    assert not inl[outliers].any()
    assert inl.sum() >= 12
    assert is_valid_trifocal(Tr)
    assert np.median(transfer_error(Tr, *xs)) < 2.0


def test_refine_keeps_exact_tensor_and_reduces_error(scene):
    _, _, xs, T = scene
    assert tensor_distance(trifocal_refine(T, *xs), T) < 1e-8
    rng = np.random.default_rng(25)
    noisy = [x + rng.normal(scale=1.0, size=x.shape) for x in xs]
    Ta = trifocal_algebraic(*noisy)  # a good but wrong start: converges to the truth
    assert tensor_distance(trifocal_refine(Ta, *xs), T) < 1e-7
    assert is_valid_trifocal(trifocal_refine(Ta, *noisy))


def test_fundamental_eight_point_robust_and_epipoles(scene):
    Ps, _, xs, _ = scene
    F = fundamental_from_cameras(Ps[0], Ps[1])
    assert tensor_distance(fundamental_eight_point(xs[0], xs[1]), F) < 1e-9
    assert tensor_distance(fundamental_eight_point(xs[0][:8], xs[1][:8]), F) < 1e-8
    x2 = xs[1].copy()
    x2[:5] += 50.0
    Fr, inl = fundamental_robust(xs[0], x2, threshold_px=1.0)
    assert not inl[:5].any() and inl[5:].all()
    assert tensor_distance(Fr, F) < 1e-4
    e1, e2 = fundamental_epipoles(F)
    C1, C2 = camera_centre(Ps[0]), camera_centre(Ps[1])
    assert np.linalg.norm(np.cross(e1, Ps[0] @ C2)) < 1e-9 * np.linalg.norm(Ps[0] @ C2)
    assert np.linalg.norm(np.cross(e2, Ps[1] @ C1)) < 1e-9 * np.linalg.norm(Ps[1] @ C1)


def test_homographies_agree(scene):
    Ps, X, xs, _ = scene
    F = fundamental_from_cameras(Ps[0], Ps[1])
    Xh = np.hstack([X[:3], np.ones((3, 1))])
    plane = np.linalg.svd(Xh)[2][-1]
    H1 = homography_from_cameras(Ps[0], Ps[1], plane)
    H2 = homography_from_fundamental(F, xs[0][:3], xs[1][:3])
    assert tensor_distance(H1, H2) < 1e-8
    S = H2.T @ F
    assert np.abs(S + S.T).max() < 1e-10  # compatible with F
    # points on the plane: robust fit recovers it
    rng = np.random.default_rng(26)
    a, b = rng.uniform(-1, 1, size=(2, 30))
    Y = X[0] + a[:, None] * (X[1] - X[0]) + b[:, None] * (X[2] - X[0])
    y1, y2 = camera_views(Ps[:2], Y)
    y2[:5] += 40.0
    Hr, inl = homography_robust(y1, y2, threshold_px=1.0)
    assert not inl[:5].any() and inl[5:].all()
    assert tensor_distance(Hr, H1) < 1e-5
    Ha, _ = homography_robust(y1[5:], y2[5:], method="all")
    assert tensor_distance(Ha, H1) < 1e-5  # OpenCV refines in single precision


def test_triangulation_and_resection_round_trip(scene):
    Ps, X, xs, _ = scene
    Xh = triangulate_points(Ps, xs)
    np.testing.assert_allclose(Xh[:, :3] / Xh[:, 3:], X, atol=1e-9)
    P = resect_camera(X, xs[1])
    assert tensor_distance(P, Ps[1]) < 1e-9


def test_desired_tensor_from_eight_points_well_posed_way():
    # T(i, d, d): linear algorithm with >= 8 points, or trifocal_from_fundamental(F(i, d))
    rng = np.random.default_rng(27)
    Pi, _, Pd = path_views("D", 0.5)[0]
    X = random_points(rng, 8)
    xi, xd = camera_views([Pi, Pd], X)
    T_true = trifocal_from_cameras(Pi, Pd, Pd)
    assert tensor_distance(trifocal_linear(xi, xd, xd), T_true) < 1e-8
    assert tensor_distance(trifocal_from_fundamental(fundamental_eight_point(xi, xd)), T_true) < 1e-8
    with pytest.raises(DegenerateGeometryError, match="do not determine"):
        trifocal_linear(xi[:7], xd[:7], xd[:7])


def test_six_points_plus_auxiliary_view_give_desired_tensor_and_resected_current():
    from uvservo.geometry import cameras_from_trifocal, fundamentals_from_trifocal, select_trifocal_solution
    from uvservo.geometry import trifocal_six_point

    Pi, Pa, Pd = path_views("D", 0.3)[0]  # auxiliary view at s = 0.3
    xi, xa, xd = camera_views([Pi, Pa, Pd], PAPER_POINTS)
    T_true = trifocal_from_cameras(Pi, Pa, Pd)
    T = select_trifocal_solution(trifocal_six_point(xi, xa, xd), reference=T_true)
    _, F31 = fundamentals_from_trifocal(T)
    assert tensor_distance(trifocal_from_fundamental(F31), trifocal_from_cameras(Pi, Pd, Pd)) < 1e-8
    # reconstruct once, then resect any current view, even at (or next to) the desired one
    C1, C2, C3 = cameras_from_trifocal(T)
    Xh = triangulate_points([C1, C2, C3], [xi, xa, xd])
    for s in (0.9, 0.999, 1.0):
        Pc = path_views("D", s)[0][1]
        xc = camera_views([Pc], PAPER_POINTS)[0]
        T_c = trifocal_from_cameras(C1, resect_camera(Xh, xc), C3)
        assert tensor_distance(T_c, trifocal_from_cameras(Pi, Pc, Pd)) < 1e-8
