"""Six-point solver: accuracy, order invariance, servo paths, near-degenerate views."""

import itertools

import numpy as np
import pytest
from geometry_helpers import best_distance, random_cameras, random_points, tensor_distance
from hypothesis import given, settings
from hypothesis import strategies as st

from uvservo.errors import DegenerateGeometryError
from uvservo.geometry import (
    is_valid_trifocal,
    select_trifocal_solution,
    six_point_cameras,
    trifocal_from_cameras,
    trifocal_incidence_residuals,
    trifocal_six_point,
)
from uvservo.geometry._linalg import homogeneous
from uvservo.geometry.synthetic import camera_views, path_views

PATH_SAMPLES = (0.1, 0.3, 0.5, 0.7, 0.9)


@settings(max_examples=60, deadline=None)
@given(st.integers(min_value=0, max_value=2**32 - 1))
def test_one_solution_is_the_true_tensor(seed):
    rng = np.random.default_rng(seed)
    Ps = random_cameras(rng)
    xs = camera_views(Ps, random_points(rng, 6))
    sols = trifocal_six_point(*xs)
    assert 1 <= len(sols) <= 3
    # the accuracy follows the random scene's conditioning: over 20000 seeds the median
    # distance is 8e-14, 99.9 % are below 3e-9 and the worst is 4e-7 (a wrong root is ~1 away)
    assert best_distance(sols, trifocal_from_cameras(*Ps)) < 1e-6
    for T in sols:
        assert np.isclose(np.linalg.norm(T), 1.0)
        assert is_valid_trifocal(T)
        r = np.abs(trifocal_incidence_residuals(T, *xs)).max(axis=(1, 2))
        scale = np.prod([np.linalg.norm(homogeneous(x), axis=1) for x in xs], axis=0)
        assert (r <= 1e-10 * scale).all()


def test_all_solutions_fit_the_six_points_and_cameras_agree():
    rng = np.random.default_rng(11)
    Ps = random_cameras(rng)
    xs = camera_views(Ps, random_points(rng, 6))
    cams = six_point_cameras(*xs)
    sols = trifocal_six_point(*xs)
    assert cams.shape[1:] == (3, 3, 4) and len(cams) == len(sols)
    for P, T in zip(cams, sols):
        assert tensor_distance(trifocal_from_cameras(*P), T) < 1e-10


@pytest.mark.parametrize("experiment", list("BCDEF"))
@pytest.mark.parametrize("s", PATH_SAMPLES)
def test_servo_paths_recover_the_true_tensor_for_permutations(experiment, s):
    Ps, xs = path_views(experiment, s)
    T_true = trifocal_from_cameras(*Ps)
    if s == 0.5:
        perms = list(itertools.permutations(range(6)))  # all 720
    else:
        rng = np.random.default_rng(int(100 * s))
        perms = [rng.permutation(6) for _ in range(40)]
    reference = None
    for p in perms:
        sols = trifocal_six_point(*[x[list(p)] for x in xs])
        assert best_distance(sols, T_true) < 1e-8
        stacked = np.array(sols)
        if reference is None:
            reference = stacked
        else:  # the same set, bit for bit: the solver sees a canonical order
            np.testing.assert_array_equal(stacked, reference)


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=0, max_value=2**32 - 1))
def test_order_invariance_on_random_scenes(seed):
    rng = np.random.default_rng(seed)
    xs = camera_views(random_cameras(rng), random_points(rng, 6))
    a = np.array(trifocal_six_point(*xs))
    p = rng.permutation(6)
    b = np.array(trifocal_six_point(*[x[p] for x in xs]))
    np.testing.assert_array_equal(a, b)


def test_select_solution_by_reference_and_by_data():
    rng = np.random.default_rng(12)
    Ps = random_cameras(rng)
    X = random_points(rng, 12)
    xs = camera_views(Ps, X)
    T_true = trifocal_from_cameras(*Ps)
    for seed in range(20):  # find a scene with 3 real solutions
        sols = trifocal_six_point(*[x[:6] for x in xs])
        if len(sols) == 3:
            break
        rng = np.random.default_rng(100 + seed)
        Ps = random_cameras(rng)
        xs = camera_views(Ps, random_points(rng, 12))
        T_true = trifocal_from_cameras(*Ps)
    noisy_ref = T_true + 1e-3 * rng.normal(size=(3, 3, 3))
    T = select_trifocal_solution(sols, reference=-noisy_ref)
    assert tensor_distance(T, T_true) < 1e-8 and (T * -noisy_ref).sum() > 0
    T = select_trifocal_solution(sols, x1=xs[0][6:], x2=xs[1][6:], x3=xs[2][6:])
    assert tensor_distance(T, T_true) < 1e-8
    with pytest.raises(DegenerateGeometryError, match="reference tensor or points"):
        select_trifocal_solution(sols)


@pytest.mark.parametrize("experiment", list("BCDEF"))
def test_current_equal_to_desired_or_initial_is_rejected(experiment):
    for s in (0.0, 1.0):
        _, xs = path_views(experiment, s)
        with pytest.raises(DegenerateGeometryError, match="identical|coincident"):
            trifocal_six_point(*xs)


@pytest.mark.parametrize("experiment", list("BCDEF"))
def test_accuracy_degrades_gracefully_near_convergence(experiment):
    # documented in docs/geometry.md: error ~ 1e-16 / (1 - s) on noise-free data
    errs = []
    for d in (1e-1, 1e-2, 1e-3):
        Ps, xs = path_views(experiment, 1.0 - d)
        errs.append(best_distance(trifocal_six_point(*xs), trifocal_from_cameras(*Ps)))
    assert errs[0] < 1e-8 and errs[1] < 1e-7 and errs[2] < 1e-5
