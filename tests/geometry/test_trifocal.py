"""Tensor conventions, tensor from cameras, epipoles, validity, transfer, T(i, d, d)."""

import numpy as np
import pytest
from geometry_helpers import random_cameras, random_points, tensor_distance
from hypothesis import given, settings
from hypothesis import strategies as st

from uvservo.errors import DegenerateGeometryError
from uvservo.geometry import (
    camera_centre,
    camera_centre_raw,
    cameras_from_trifocal,
    fundamental_from_cameras,
    fundamental_raw,
    fundamentals_from_trifocal,
    is_valid_trifocal,
    normalize_fundamental,
    normalize_homography,
    normalize_tensor,
    tensor_to_vector,
    transfer_error,
    transfer_points,
    trifocal_epipoles,
    trifocal_from_cameras,
    trifocal_from_fundamental,
    trifocal_incidence_residuals,
    trifocal_raw,
    trifocal_validity_error,
    vector_to_tensor,
)
from uvservo.geometry._linalg import homogeneous, skew
from uvservo.geometry.synthetic import camera_views, path_views

seeds = st.integers(min_value=0, max_value=2**32 - 1)


def canonical(rng):
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    return P1, rng.normal(size=(3, 4)), rng.normal(size=(3, 4))


def test_canonical_formula_is_hz_15_1():
    P1, P2, P3 = canonical(np.random.default_rng(0))
    T = np.stack([np.outer(P2[:, i], P3[:, 3]) - np.outer(P2[:, 3], P3[:, i]) for i in range(3)])
    np.testing.assert_allclose(trifocal_raw(P1, P2, P3), T, atol=1e-14)
    np.testing.assert_allclose(trifocal_from_cameras(P1, P2, P3), normalize_tensor(T), atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(seeds)
def test_tensor_from_random_cameras_satisfies_trilinearities(seed):
    rng = np.random.default_rng(seed)
    Ps = [rng.normal(size=(3, 4)) for _ in range(3)]
    X = np.hstack([rng.normal(size=(10, 3)), np.ones((10, 1))])
    h = [X @ P.T for P in Ps]
    ok = np.all([np.abs(v[:, 2]) > 1e-3 * np.linalg.norm(v, axis=1) for v in h], axis=0)
    xs = [v[ok, :2] / v[ok, 2:] for v in h]
    if ok.sum() == 0:
        return
    T = trifocal_from_cameras(*Ps)
    r = trifocal_incidence_residuals(T, *xs)
    scale = np.prod([np.linalg.norm(homogeneous(x), axis=1) for x in xs], axis=0)
    assert np.abs(r).max(axis=(1, 2)).max() / 1.0 <= 1e-9 * scale.max()
    assert (np.abs(r).max(axis=(1, 2)) <= 1e-9 * scale).all()


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_tensor_is_invariant_to_the_projective_frame(seed):
    rng = np.random.default_rng(seed)
    Ps = [rng.normal(size=(3, 4)) for _ in range(3)]
    H = rng.normal(size=(4, 4))
    assert tensor_distance(trifocal_from_cameras(*Ps), trifocal_from_cameras(*[P @ H for P in Ps])) < 1e-9


def test_vectorization_is_c_order_and_invertible():
    T = np.arange(27.0).reshape(3, 3, 3)
    t = tensor_to_vector(T)
    assert t[9 * 1 + 3 * 2 + 0] == T[1, 2, 0]
    np.testing.assert_array_equal(vector_to_tensor(t), T)
    np.testing.assert_array_equal(t, T.reshape(27))


def test_normalize_tensor_unit_norm_and_sign_rules():
    rng = np.random.default_rng(1)
    T = rng.normal(size=(3, 3, 3))
    N = normalize_tensor(-3.0 * T)
    assert np.isclose(np.linalg.norm(N), 1.0)
    assert N.reshape(27)[np.abs(N).argmax()] > 0
    np.testing.assert_allclose(normalize_tensor(T), normalize_tensor(-T))
    ref = -normalize_tensor(T)
    assert (normalize_tensor(T, reference=ref) * ref).sum() > 0
    for f in (normalize_fundamental, normalize_homography):
        M = f(-2.0 * rng.normal(size=(3, 3)))
        assert np.isclose(np.linalg.norm(M), 1.0) and M.reshape(9)[np.abs(M).argmax()] > 0


def test_tensor_sequence_normalized_against_previous_is_continuous():
    prev, steps = None, []
    for s in np.linspace(0.05, 0.95, 91):
        Ps, _ = path_views("F", s)
        T = trifocal_raw(*Ps) * (1.0 if int(s * 100) % 2 else -1.0)  # arbitrary sign flips
        T = normalize_tensor(T, reference=prev)
        if prev is not None:
            steps.append(np.linalg.norm(T - prev))
        prev = T
    assert max(steps) < 0.1


@settings(max_examples=30, deadline=None)
@given(seeds)
def test_cameras_and_epipoles_from_tensor_round_trip(seed):
    rng = np.random.default_rng(seed)
    Ps = random_cameras(rng)
    T = trifocal_from_cameras(*Ps)
    e2, e3 = trifocal_epipoles(T)
    C1 = np.linalg.svd(Ps[0])[2][-1]
    assert np.linalg.norm(np.cross(e2, Ps[1] @ C1)) < 1e-8 * np.linalg.norm(Ps[1] @ C1)
    assert np.linalg.norm(np.cross(e3, Ps[2] @ C1)) < 1e-8 * np.linalg.norm(Ps[2] @ C1)
    assert tensor_distance(trifocal_from_cameras(*cameras_from_trifocal(T)), T) < 1e-9
    assert is_valid_trifocal(T) and trifocal_validity_error(T) < 1e-10
    F21, F31 = fundamentals_from_trifocal(T)
    assert tensor_distance(F21, fundamental_from_cameras(Ps[0], Ps[1])) < 1e-9
    assert tensor_distance(F31, fundamental_from_cameras(Ps[0], Ps[2])) < 1e-9


def test_perturbed_tensor_is_not_valid():
    Ps = random_cameras(np.random.default_rng(3))
    T = trifocal_from_cameras(*Ps) + 1e-3 * np.random.default_rng(4).normal(size=(3, 3, 3))
    assert not is_valid_trifocal(T, tol=1e-6)
    assert trifocal_validity_error(T) > 1e-5


def test_transfer_is_exact_on_noise_free_data():
    rng = np.random.default_rng(5)
    Ps = random_cameras(rng)
    xs = camera_views(Ps, random_points(rng, 30))
    T = trifocal_from_cameras(*Ps)
    np.testing.assert_allclose(transfer_points(T, xs[0], xs[1]), xs[2], atol=1e-7)
    assert transfer_error(T, *xs).max() < 1e-7


def test_transfer_works_for_collinear_centres():
    # experiment C: pure translation along the optical axis, all centres on one line
    Ps, xs = path_views("C", 0.5)
    T = trifocal_from_cameras(*Ps)
    assert transfer_error(T, *xs).max() < 1e-7


@pytest.mark.parametrize("experiment", list("BCDEF"))
def test_tensor_of_repeated_view_from_fundamental(experiment):
    Pi, _, Pd = path_views(experiment, 0.5)[0]
    F = fundamental_from_cameras(Pi, Pd)
    T = trifocal_from_fundamental(F)
    assert tensor_distance(T, trifocal_from_cameras(Pi, Pd, Pd)) < 1e-12
    # T_i = -[f_i]_x, independent of the epipole
    np.testing.assert_allclose(T, normalize_tensor(-skew(F.T)), atol=1e-15)


def test_repeated_view_ambiguity_cancels():
    rng = np.random.default_rng(6)
    Pi, _, Pd = random_cameras(rng)
    F = fundamental_from_cameras(Pi, Pd)
    e = np.linalg.svd(F)[0][:, 2]
    P1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    T = trifocal_from_fundamental(F)
    for _ in range(5):
        v, k = rng.normal(size=3), rng.uniform(0.5, 2.0)
        P2 = np.column_stack([skew(e) @ F + np.outer(e, v), k * e])
        assert tensor_distance(trifocal_from_cameras(P1, P2, P2), T) < 1e-12


def test_trifocal_from_fundamental_projects_to_rank_two():
    F = fundamental_from_cameras(*random_cameras(np.random.default_rng(7))[:2])
    Fn = F + 1e-6 * np.random.default_rng(8).normal(size=(3, 3))
    assert tensor_distance(trifocal_from_fundamental(Fn), trifocal_from_fundamental(F)) < 1e-4
    assert is_valid_trifocal(trifocal_from_fundamental(Fn))


def test_coincident_views_two_and_three_are_allowed_one_and_two_are_not():
    Pi, _, Pd = random_cameras(np.random.default_rng(9))
    trifocal_from_cameras(Pi, Pd, Pd)
    with pytest.raises(DegenerateGeometryError, match="coincident"):
        trifocal_from_cameras(Pi, 2.0 * Pi, Pd)
    with pytest.raises(DegenerateGeometryError, match="coincident"):
        trifocal_from_cameras(Pi, Pd, Pi)


def test_raw_kernels_are_the_checked_functions_unnormalized():
    Ps = random_cameras(np.random.default_rng(11))
    np.testing.assert_allclose(normalize_tensor(trifocal_raw(*Ps)), trifocal_from_cameras(*Ps), atol=1e-14)
    np.testing.assert_allclose(normalize_fundamental(fundamental_raw(*Ps[:2])), fundamental_from_cameras(*Ps[:2]), atol=1e-14)
    C = camera_centre_raw(np.stack(Ps))  # batched
    for P, C_raw in zip(Ps, C):
        np.testing.assert_allclose(camera_centre(P), C_raw / np.linalg.norm(C_raw), atol=1e-14)
        assert np.abs(P @ C_raw).max() < 1e-9 * np.linalg.norm(C_raw) * np.linalg.norm(P)
