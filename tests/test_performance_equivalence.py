"""The fast paths give what the plain computations give.

Each test runs a fast path of issue 12 against the straightforward
computation it replaces: the sample memory's indexed neighbourhood query
against brute force, and the least-squares estimator with and without the
index. No timing here: the figures are in ``benchmarks/``.
"""

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from helpers import brute_force_neighbours
from uvservo.estimation import SampleMemory
from uvservo_plugins.jacobian_estimators.least_squares import LeastSquaresJacobianEstimator


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    capacity=st.integers(2, 400),
    rebuild_every=st.integers(1, 6),
    n_inserts=st.integers(0, 900),
    radius=st.floats(0.02, 0.6),
    step=st.sampled_from([0.0, 0.01, 0.05]),
)
def test_memory_neighbourhood_is_the_brute_force_one(seed, capacity, rebuild_every, n_inserts, radius, step):
    """Scanned, one-tree and two-tree queries, through wrap-around and eviction, return the brute-force set."""
    rng = np.random.default_rng(seed)
    memory = SampleMemory(4, 3, capacity, rebuild_every=rebuild_every)
    # a walk (step > 0) or a coarse grid (step 0: ties and duplicates)
    if step:
        points = np.cumsum(rng.normal(0.0, step, size=(n_inserts, 4)), axis=0)
    else:
        points = np.round(rng.uniform(-0.5, 0.5, size=(n_inserts, 4)), 1)
    seen_two_trees = False
    for k, q in enumerate(points):
        memory.add(q, np.array([k, -k, 0.0]))
        if k % 5 == 0:
            q_c = q + (rng.normal(0.0, radius / 2, 4) if step else 0.0)
            seqs, slots, dist, diff = memory.neighbourhood_unchecked(q_c, radius)
            np.testing.assert_array_equal(seqs, brute_force_neighbours(memory, q_c, radius))
            np.testing.assert_array_equal(memory.s_buffer[slots, 0], seqs)  # the slots hold those samples
            np.testing.assert_array_equal(diff, memory.q_buffer[slots] - q_c)
            np.testing.assert_array_equal(dist, np.linalg.norm(diff, axis=1))
            seen_two_trees |= memory._recent is not None
        if k == n_inserts // 2 and k % 3 == 0:
            memory.discard_before(k - capacity // 3)
    assert len(memory) <= capacity
    if n_inserts > 64 * rebuild_every + 2 * capacity and capacity > 64 * rebuild_every:
        assert memory.indexed


def test_memory_goes_through_every_regime():
    """One memory, filled well past its capacity, is scanned, then indexed by one tree, then by two."""
    rng = np.random.default_rng(1)
    memory = SampleMemory(6, 2, 2000, rebuild_every=4)
    regimes = set()
    walk = np.cumsum(rng.normal(0.0, 0.01, size=(3000, 6)), axis=0)
    for k, q in enumerate(walk):
        memory.add(q, np.array([k, 0.0]))
        regimes.add("scan" if not memory.indexed else ("two trees" if memory._recent is not None else "one tree"))
        if k % 37 == 0:
            np.testing.assert_array_equal(memory.query(q, 0.1), brute_force_neighbours(memory, q, 0.1))
    assert regimes == {"scan", "one tree", "two trees"}


def _walk_estimates(rebuild_every: int, steps: int = 400) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 6))
    f = lambda q: A @ q + 0.1 * np.sin(q).sum()  # noqa: E731
    est = LeastSquaresJacobianEstimator(memory_size=300, rebuild_every=rebuild_every, radius_rad=0.08)
    est.reset(6, 5)
    q = np.zeros(6)
    est.initialize(q, f(q), A + 0.01)
    out = []
    for _ in range(steps):
        q = q + rng.normal(0.0, 0.01, 6)
        est.update(q, f(q))
        out.append(est.jacobian(q))
    return out


def test_least_squares_estimates_do_not_depend_on_the_index():
    """The same samples give bit-identical Jacobians whether the memory is scanned or indexed."""
    scanned = _walk_estimates(rebuild_every=10**6)
    indexed = _walk_estimates(rebuild_every=1)
    for J_scan, J_index in zip(scanned, indexed):
        np.testing.assert_array_equal(J_scan, J_index)


# ------------------------------------------------------------------ kinematics


from scipy.spatial.transform import Rotation  # noqa: E402

from uvservo.math import kinematics  # noqa: E402
from uvservo.math.kinematics import (  # noqa: E402
    PUMA560_DH,
    PUMA560_JOINT_LIMITS_RAD,
    DHChain,
    forward_kinematics,
    inverse_kinematics,
    puma560_ik_solutions,
)

_joint_vectors = st.lists(st.floats(-3.5, 3.5, allow_nan=False), min_size=6, max_size=6).map(np.array)


@settings(max_examples=60, deadline=None)
@given(q=_joint_vectors, tool=st.booleans())
def test_dh_chain_is_forward_kinematics_to_the_last_bit(q, tool):
    T_tool = Rotation.from_euler("xyz", [5, -10, 45], degrees=True).as_matrix() if tool else None
    T_tool = None if T_tool is None else np.block([[T_tool, np.array([[0.01], [-0.02], [0.06]])], [np.zeros((1, 3)), 1.0]])
    np.testing.assert_array_equal(DHChain(PUMA560_DH, T_tool).pose(q), forward_kinematics(PUMA560_DH, q, T_tool=T_tool))


@settings(max_examples=200, deadline=None)
@given(rotvec=st.lists(st.floats(-3.2, 3.2, allow_nan=False), min_size=3, max_size=3), scale=st.sampled_from([1.0, 1e-3, 1e-7]))
def test_rotation_vector_is_scipys_to_the_last_bit(rotvec, scale):
    R = Rotation.from_rotvec(np.array(rotvec) * scale).as_matrix()
    np.testing.assert_array_equal(kinematics._rotvec(R), Rotation.from_matrix(R).as_rotvec())


def test_rotation_vector_of_a_matrix_that_is_not_a_rotation_goes_through_scipy():
    R = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix() * (1 + 1e-9)  # not orthonormal to 1e-14
    np.testing.assert_array_equal(kinematics._rotvec(R), Rotation.from_matrix(R).as_rotvec())


@settings(max_examples=60, deadline=None)
@given(u=st.lists(st.floats(0.02, 0.98), min_size=6, max_size=6))
def test_closed_form_solutions_reach_the_pose_and_include_the_configuration(u):
    lo, hi = PUMA560_JOINT_LIMITS_RAD[:, 0], PUMA560_JOINT_LIMITS_RAD[:, 1]
    q = lo + np.array(u) * (hi - lo)
    assume(abs(np.sin(q[4])) > 1e-3)  # at the wrist singularity joints 4 and 6 split arbitrarily
    T = forward_kinematics(PUMA560_DH, q)
    solutions = puma560_ik_solutions(T)
    assert 1 <= len(solutions) <= 8
    for s in solutions:
        assert np.abs(forward_kinematics(PUMA560_DH, s) - T).max() < 1e-9
    wrapped = np.angle(np.exp(1j * (solutions - q)))
    assert np.abs(wrapped).max(axis=1).min() < 1e-7


def test_closed_form_ik_takes_the_numerical_branch():
    """On sampled goals of the reference scenario the closed-form path ends where the numerical one does."""
    from uvservo.math.goals import sample_goals
    from uvservo.math.scenario import desired_camera_transform, target_points
    from uvservo.math.transforms import transform_points
    from uvservo_plugins.robots.puma560 import Puma560Robot

    robot = Puma560Robot()
    T0 = robot.camera_pose()
    points = transform_points(T0, target_points(None))
    goals = sample_goals(25, 3, pivot="camera")
    compared = 0
    for rot, trans in zip(goals.rotation_deg, goals.translation_m):
        T_d = T0 @ desired_camera_transform(tuple(rot), tuple(trans), "camera", transform_points(np.linalg.inv(T0), points))
        args = (PUMA560_DH, T_d, robot.q_start, PUMA560_JOINT_LIMITS_RAD)
        try:
            numeric = inverse_kinematics(*args, T_tool=robot.T_flange_cam)
        except Exception:
            continue
        closed = inverse_kinematics(*args, T_tool=robot.T_flange_cam, closed_form=True)
        assert np.abs(closed - numeric).max() < 1e-10
        compared += 1
    assert compared >= 20


# ------------------------------------------------------------------ geometry


from uvservo.geometry.reconstruction import ResectionViews, resect_camera  # noqa: E402


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_views=st.integers(1, 6), n_points=st.integers(6, 10))
def test_batched_resection_is_resect_camera_to_the_last_bit(seed, n_views, n_points):
    rng = np.random.default_rng(seed)
    X = np.c_[rng.normal(size=(n_points, 3)), np.ones(n_points)]
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    views = []
    for _ in range(n_views):
        P = np.c_[np.eye(3) + rng.normal(0, 0.1, (3, 3)), rng.normal(0, 0.1, 3) + [0, 0, 3]]
        h = X @ P.T
        views.append(800 * h[:, :2] / h[:, 2:] + 500 + rng.normal(0, 0.5, (n_points, 2)))
    batched = ResectionViews(views).resect(X)
    for P, x in zip(batched, views):
        np.testing.assert_array_equal(P, resect_camera(X, x))


# ------------------------------------------------------------------ images


import cv2  # noqa: E402

from uvservo.interfaces import Observation  # noqa: E402


def _blobs_full_image(image, threshold=20, min_area=12, first_level=250, level_step=12, ids=np.arange(6)):
    """The extraction as it was: components of the whole image."""
    mask = (image > threshold).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    found = {}
    for label in range(1, count):
        x, y, w, h, area = stats[label]
        if area < min_area:
            continue
        window = labels[y : y + h, x : x + w] == label
        pixels = image[y : y + h, x : x + w]
        patch = pixels * window.astype(float)
        level = float(np.median(pixels[window]))
        pid = int(round((first_level - level) / level_step))
        total = patch.sum()
        yy, xx = np.mgrid[y : y + h, x : x + w]
        found.setdefault(pid, []).append(np.array([(patch * xx).sum() / total + 0.5, (patch * yy).sum() / total + 0.5]))
    xy = np.full((len(ids), 2), np.nan)
    for row, pid in enumerate(ids):
        if len(found.get(int(pid), [])) == 1:
            xy[row] = found[int(pid)][0]
    return xy


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_markers=st.integers(0, 8),
    noise=st.sampled_from([0.0, 0.0, 4.0, 12.0]),
    radius=st.floats(1.5, 9.0),
)
def test_blob_centroids_are_those_of_the_whole_image(seed, n_markers, noise, radius):
    """Markers anywhere (at the borders, touching, duplicated ids, in noise): the centroids of full-image labelling."""
    rng = np.random.default_rng(seed)
    image = np.zeros((120, 160), dtype=np.uint8)
    for _ in range(n_markers):
        level = 250 - 12 * int(rng.integers(0, 7))
        centre = (int(rng.integers(-5, 165)), int(rng.integers(-5, 125)))
        cv2.circle(image, centre, int(round(radius)), level, -1, lineType=cv2.LINE_AA)
    if noise:
        image = np.clip(image + rng.normal(0, noise, image.shape), 0, 255).astype(np.uint8)
    blobs = __import__("uvservo").make("feature_extractors", "blobs")
    got = blobs.extract(Observation(image_size=(160, 120), image=image, ids=np.arange(6))).xy
    np.testing.assert_array_equal(got, _blobs_full_image(image))


def test_marker_region_render_holds_every_marker_pixel():
    """region='markers' draws the box around the markers: every marker pixel of the full render is in it,
    and the two images differ by TinyRenderer's rounding alone (a rim pixel in a few frames)."""
    import uvservo
    from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
    from uvservo.math.transforms import euler_xyz_deg, make_transform
    from uvservo.sim import Scene

    full = uvservo.make("cameras", "pybullet-camera", image_width_px=400, image_height_px=400, focal_length_px=320,
                        region="full")
    box = uvservo.make("cameras", "pybullet-camera", image_width_px=400, image_height_px=400, focal_length_px=320,
                       region="markers")
    scene = Scene(DEFAULT_TARGET_POINTS_M)
    rng = np.random.default_rng(0)
    differing = 0
    for _ in range(12):
        T = make_transform(euler_xyz_deg(rng.uniform(-15, 15, 3) + [0, 0, rng.uniform(-180, 180)]),
                           rng.uniform(-0.15, 0.15, 3) * [1, 1, 2])
        a, b = full.render(T, scene).image, box.render(T, scene).image
        x0, y0, x1, y1 = box._marker_box(T, scene.points_world)
        outside = a.copy()
        outside[y0:y1, x0:x1] = 0
        assert not outside.any()
        differing += int((a != b).sum())
    assert differing <= 6


# ------------------------------------------------------------------ the control step


import math  # noqa: E402

import pytest  # noqa: E402

from uvservo.config import RunConfig  # noqa: E402
from uvservo.estimation.least_squares import solve_jacobian_lstsq_unchecked  # noqa: E402
from uvservo.interfaces import ImagePoints  # noqa: E402
from uvservo.math.control import clamp_joint_limits, saturate, within_joint_limits  # noqa: E402
from uvservo.math.projection import intrinsic_matrix, project_points  # noqa: E402
from uvservo.math.transforms import euler_xyz_deg, make_transform  # noqa: E402
from uvservo.servo.schedule import PathGoal  # noqa: E402
from uvservo.sim import Scene  # noqa: E402
from uvservo_plugins.cameras.pinhole import PinholeCamera  # noqa: E402
from uvservo_plugins.projective_features.trifocal import TrifocalFeature  # noqa: E402

def _taught(points: int = 6, **feature):
    """A trifocal feature started on views of a seeded target, and the views: ``(feature, initial, desired, auxiliary)``."""
    rng = np.random.default_rng(points)
    X = np.c_[rng.uniform(-0.2, 0.2, (points, 2)), rng.uniform(0.9, 1.1, points)]
    K = intrinsic_matrix(800.0, 500.0, 500.0)
    view = lambda rot, t: project_points(K, make_transform(euler_xyz_deg(rot), t), X)  # noqa: E731
    initial, desired = view([0, 0, 0], [0, 0, 0]), view([5, -4, 60], [0.05, 0.02, 0.2])
    auxiliary = [view([5 + a, -4 - a, 60 + a], [0.05, 0.02 + 0.01 * a, 0.2]) for a in (1, 2)]
    f = TrifocalFeature(**feature)
    f.start(initial, desired, auxiliary)
    return f, initial, desired, auxiliary


def test_the_planned_path_holds_the_goals_the_loop_computed_as_it_went():
    f, initial, desired, _ = _taught()
    s_desired = f.compute(initial, desired, desired)
    goal = PathGoal(f, initial, desired, s_desired, RunConfig())
    # as the schedule computed them, one view at a time while t advanced
    t, targets = 0.0, []
    while t < 1.0:
        targets.append(f.compute(initial, goal.path(t), desired))
        t = min(1.0, t + goal.dt)
    assert len(goal._targets) == len(targets) + 1 and goal._ts[-1] == 1.0
    for planned, computed in zip(goal._targets, targets):
        np.testing.assert_array_equal(planned, computed)
    np.testing.assert_array_equal(goal._targets[-1], s_desired)


def test_virtual_views_leave_the_tracked_camera_and_the_ransac_stream_alone():
    f, initial, desired, _ = _taught(points=9)
    assert f._ransac  # 9 points: the current camera is resected by RANSAC
    seen = desired.copy()
    seen[2] += 40.0  # a wrong correspondence: RANSAC draws samples
    f.compute(initial, seen, desired)
    P_last, inliers, state = f._P_last.copy(), f.last_inliers.copy(), f._rng.bit_generator.state
    path = PathGoal(f, initial, desired, f.compute(initial, desired, desired), RunConfig())
    f._P_last, f.last_inliers, f._rng.bit_generator.state = P_last, inliers, state  # compute() above moved them
    f.view_features(initial, path._views[:-1], desired)
    np.testing.assert_array_equal(f._P_last, P_last)
    np.testing.assert_array_equal(f.last_inliers, inliers)
    assert f._rng.bit_generator.state == state


def test_a_virtual_view_must_be_finite():
    f, initial, desired, _ = _taught()
    bad = desired.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="virtual view must be finite"):
        f.view_features(initial, [bad], desired)


_floats = st.floats(-1e3, 1e3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    d=st.lists(st.tuples(_floats, _floats), min_size=1, max_size=9),
    missing=st.booleans(),
)
def test_the_path_gate_distance_is_numpys(d, missing):
    points = np.array(d, dtype=float)
    view = np.zeros_like(points)
    if missing:
        points[0] = np.nan
    goal = PathGoal.__new__(PathGoal)
    goal.view = view
    expected = float(np.max(np.linalg.norm(points - view, axis=1)))
    got = goal._farthest(points)
    assert (math.isnan(got) and math.isnan(expected)) or got == expected


@settings(max_examples=200, deadline=None)
@given(v=st.lists(st.floats(-10, 10, allow_nan=False), min_size=1, max_size=7), speed=st.floats(0.01, 5))
def test_saturation_is_the_plain_one(v, speed):
    qdot = np.array(v)
    peak = float(np.abs(qdot).max())
    expected = qdot * (speed / peak) if peak > speed else qdot
    np.testing.assert_array_equal(saturate(qdot, speed), expected)


@settings(max_examples=300, deadline=None)
@given(
    q=st.lists(st.floats(-3.0, 3.0), min_size=6, max_size=6),
    qdot=st.lists(st.floats(-2.0, 2.0), min_size=6, max_size=6),
    dt=st.sampled_from([0.0, 0.05, 0.1, 1.0]),
    margin=st.sampled_from([0.0, 0.005, 0.1]),
)
def test_the_joint_limit_test_on_floats_is_the_array_test(q, qdot, dt, margin):
    q, qdot = np.array(q), np.array(qdot)
    limits = np.array([[-2.5, 2.5]] * 6)
    lo, hi = limits[:, 0] + margin - q, limits[:, 1] - margin - q
    step = qdot * dt
    expected = bool(np.all((step <= np.maximum(hi, 0.0)) & (step >= np.minimum(lo, 0.0))))
    assert within_joint_limits(q, qdot, limits, dt, margin) == expected
    if expected:  # clamping then leaves the command as it is
        assert clamp_joint_limits(q, qdot, limits, dt, margin, np.eye(6)) is qdot


@pytest.mark.filterwarnings("ignore:overflow encountered in dot")  # the overflowing x . x sends it to the elementwise test
@settings(max_examples=200, deadline=None)
@given(
    xy=st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e200, 1e200)), min_size=0, max_size=8)
)
def test_missing_flags_are_the_elementwise_ones(xy):
    xy = np.array(xy, dtype=float).reshape(-1, 2)
    found = ImagePoints(xy=xy, ids=np.arange(len(xy)))
    np.testing.assert_array_equal(found.missing, ~np.all(np.isfinite(xy), axis=1))


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), depth=st.floats(-1.0, 3.0), spread=st.floats(0.01, 2.0))
def test_projection_and_the_image_border_are_the_plain_ones(seed, depth, spread):
    rng = np.random.default_rng(seed)
    X = np.c_[rng.normal(0, spread, (7, 2)), depth + rng.normal(0, 0.5, 7)]
    K = intrinsic_matrix(800.0, 500.0, 500.0)
    T = np.eye(4)
    z = X[:, 2]
    expected = (X @ K.T)[:, :2] / np.where(z < 1e-3, np.nan, z)[:, None]
    np.testing.assert_array_equal(project_points(K, T, X, 1e-3), expected)
    camera = PinholeCamera()
    size = camera._size
    outside = ((expected < 0.0) | (expected > size)).any(axis=1)
    plain = expected.copy()
    plain[outside] = np.nan
    np.testing.assert_array_equal(camera.render(T, Scene(X)).points, plain)


def test_the_lazy_residual_is_the_eager_one():
    rng = np.random.default_rng(3)
    dq, ds, J0 = rng.normal(size=(9, 6)), rng.normal(size=(9, 23)), rng.normal(size=(23, 6))
    for fit_offset in (False, True):
        J, eager = solve_jacobian_lstsq_unchecked(dq.copy(), ds.copy(), None, J0, 1e-8, fit_offset)
        J_lazy, lazy = solve_jacobian_lstsq_unchecked(dq.copy(), ds.copy(), None, J0, 1e-8, fit_offset, 1e-10, None, True)
        np.testing.assert_array_equal(J, J_lazy)
        assert lazy.residual_rms == eager.residual_rms and lazy.condition == eager.condition
        np.testing.assert_array_equal(lazy.singular_values, eager.singular_values)
