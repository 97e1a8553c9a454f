"""Image noise measured at teaching, and what the servo does with it."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uvservo
from uvservo import RunConfig
from uvservo.estimation.health import JacobianHealth
from uvservo.servo.noise import Settings, convergence_tolerance_px, dither_noise, feature_noise, pixel_noise, robust_mean
from uvservo.servo.whitening import FeatureWhitening
from uvservo.sim import Scene

REFERENCE = "examples/configs/reference_kinematic.toml"


@settings(derandomize=True, max_examples=25, deadline=None)
@given(sigma=st.floats(0.05, 3.0), frames=st.integers(10, 40), seed=st.integers(0, 2**16))
def test_pixel_noise_recovers_the_noise_of_still_frames(sigma, frames, seed):
    rng = np.random.default_rng(seed)
    true = rng.uniform(0, 1000, (8, 2))
    measured = pixel_noise(true + rng.normal(0.0, sigma, (frames, 8, 2)))
    assert measured == pytest.approx(sigma, rel=0.35)


def test_pixel_noise_ignores_wrong_correspondences_and_rounding():
    rng = np.random.default_rng(1)
    frames = rng.normal(0.0, 0.5, (20, 12, 2)) + rng.uniform(0, 1000, (12, 2))
    wrong = rng.random((20, 12)) < 0.1
    frames[wrong] = rng.uniform(0, 1000, (int(wrong.sum()), 2))
    assert pixel_noise(frames) == pytest.approx(0.5, rel=0.2)
    still = np.broadcast_to(rng.uniform(0, 1000, (6, 2)), (10, 6, 2)) + 1e-13 * rng.normal(size=(10, 6, 2))
    assert pixel_noise(still) == 0.0
    assert pixel_noise(still[:1]) == 0.0


def _dithered_views(rng, pairs, error_px, outliers=0.0, n=6, points=8):
    """Views of points moving linearly and quadratically with q, with an error that depends on the pose only."""
    centre = rng.uniform(100, 900, (points, 2))
    J, H = rng.normal(0, 800, (points, 2, n)), rng.normal(0, 2000, (points, 2, n, n))
    d = 0.002 * rng.normal(size=(pairs, n))
    error = {}  # the same pose gives the same error, as a renderer would

    def view(dq):
        key = tuple(np.round(dq, 12))
        error.setdefault(key, rng.normal(0.0, error_px, (points, 2)))
        x = centre + J @ dq + 0.5 * np.einsum("pcij,i,j->pc", H, dq, dq) + error[key]
        wrong = rng.random(points) < outliers
        x[wrong] = rng.uniform(0, 1000, (int(wrong.sum()), 2))
        return x

    plus, minus = np.array([view(x) for x in d]), np.array([view(-x) for x in d])
    return d, plus, minus, centre


@settings(derandomize=True, max_examples=20, deadline=None)
@given(sigma=st.floats(0.02, 1.0), seed=st.integers(0, 2**16))
def test_dither_noise_recovers_an_error_that_depends_on_the_pose(sigma, seed):
    d, plus, minus, centre = _dithered_views(np.random.default_rng(seed), 12, sigma)
    assert dither_noise(d, plus, minus, centre) == pytest.approx(sigma, rel=0.35)
    # the same views seen twice over show nothing more: a pose repeated is no new draw
    assert dither_noise(np.vstack([d, d]), np.vstack([plus, plus]), np.vstack([minus, minus]), centre) < sigma


def test_dither_noise_is_zero_for_smooth_image_motion_and_ignores_wrong_correspondences():
    rng = np.random.default_rng(3)
    d, plus, minus, centre = _dithered_views(rng, 10, 0.0)
    assert dither_noise(d, plus, minus, centre) == 0.0  # the curvature cancels in opposite pairs
    d, plus, minus, centre = _dithered_views(rng, 12, 0.1, outliers=0.1, points=12)
    assert dither_noise(d, plus, minus, centre) == pytest.approx(0.1, rel=0.35)
    assert dither_noise(d[:7], plus[:7], minus[:7], centre) == 0.0  # one degree of freedom left: no estimate


def test_pose_noise_sets_the_tolerance_but_not_the_frames_averaged():
    pose_only = Settings.resolve(RunConfig(), 0.1, 6, frame_noise_px=0.0)
    assert pose_only.teach_frames == 1 and pose_only.exploration_frames == 1
    assert pose_only.tolerance_px == pytest.approx(convergence_tolerance_px(0.0, 6, 10, 1, 0.1))
    assert pose_only.tolerance_px > Settings.resolve(RunConfig(), 0.1, 6).tolerance_px
    assert Settings.resolve(RunConfig(), 0.5, 6, frame_noise_px=0.5) == Settings.resolve(RunConfig(), 0.5, 6)


def test_robust_mean_leaves_out_outliers_and_points_missing_in_most_frames():
    rng = np.random.default_rng(2)
    truth = rng.uniform(0, 1000, (6, 2))
    frames = truth + rng.normal(0.0, 0.5, (30, 6, 2))
    frames[3, 2] = [5.0, 990.0]  # a wrong correspondence
    frames[:20, 4] = np.nan  # point 4 mostly missing
    mean = robust_mean(frames)
    assert np.all(np.isnan(mean[4]))
    ok = np.delete(np.arange(6), 4)
    assert np.max(np.abs(mean[ok] - truth[ok])) < 0.5
    assert np.linalg.norm(mean[2] - truth[2]) < 0.5  # the outlier did not move it


def test_settings_follow_the_noise_unless_the_run_sets_them():
    quiet = Settings.resolve(RunConfig(), 0.0, 6)
    assert (quiet.tolerance_px, quiet.settle_steps, quiet.exploration_step_rad) == (0.01, 1, 1e-3)
    assert (quiet.exploration_frames, quiet.teach_frames) == (1, 1)
    noisy = Settings.resolve(RunConfig(), 0.5, 6)
    assert noisy.settle_steps == 10 and noisy.exploration_frames == 10
    assert noisy.exploration_step_rad == pytest.approx(0.05)
    assert noisy.teach_frames == 205  # (0.5 / 0.035)^2
    assert noisy.tolerance_px == pytest.approx(convergence_tolerance_px(0.5, 6, 10, 205))
    assert 0.4 < noisy.tolerance_px < 1.0
    told = Settings.resolve(RunConfig(tolerance_px=2.0, teach_frames=5, exploration_step_rad=0.01), 0.5, 6)
    assert (told.tolerance_px, told.teach_frames, told.exploration_step_rad) == (2.0, 5, 0.01)


def test_the_tolerance_is_met_19_times_in_20_at_the_goal():
    rng = np.random.default_rng(3)
    noise, n, views, teach = 0.5, 6, 10, 52
    tol = convergence_tolerance_px(noise, n, views, teach) / 1.25  # without the margin
    goal = rng.normal(0, noise / np.sqrt(teach), (4000, n, 2))
    mean_view = rng.normal(0, noise / np.sqrt(views), (4000, n, 2))
    met = np.linalg.norm(mean_view - goal, axis=2).max(axis=1) <= tol
    assert met.mean() == pytest.approx(0.95, abs=0.015)


def test_whitening_equalises_the_noise_and_is_none_without_noise():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(27, 3)) * [0.05, 0.01, 0.002]
    samples = rng.normal(size=(400, 3)) @ A.T + 1e-4 * rng.normal(size=(400, 27))
    w = FeatureWhitening.from_samples(samples - samples.mean(axis=0))
    C = np.cov((samples @ w.L.T).T)
    top = np.linalg.eigvalsh(C)[-3:]
    assert top.max() / top.min() < 1.5  # the three noisy directions weigh alike now
    assert FeatureWhitening.from_samples(np.zeros((10, 27))) is None
    np.testing.assert_allclose(feature_noise(np.ones((5, 4))), 0.0)


def test_the_health_check_judges_predictions_against_the_noise():
    health = JacobianHealth(max_relative_error=0.5, patience=1)
    J = np.eye(3)
    health.start(J)
    noise = np.full(3, 0.01)
    # a step within the noise is not judged, however wrong the prediction looks
    health.set_noise(noise)
    assert health.observe(J, np.zeros(3), np.array([0.02, -0.01, 0.0])) is None
    # well above the noise, a good prediction passes and a bad one fails
    dq = np.array([0.3, 0.0, 0.0])
    assert health.observe(J, dq, J @ dq + 0.01) < 0.1
    assert not health.needs_exploration
    assert health.observe(J, dq, np.array([0.0, 0.3, 0.0])) > 0.5
    assert health.needs_exploration
    # without noise, the plain relative error
    plain = JacobianHealth(max_relative_error=0.5, patience=1)
    plain.start(J)
    assert plain.observe(J, np.zeros(3), np.array([0.02, -0.01, 0.0])) == pytest.approx(1.0)


def test_outliers_are_seeded_and_leave_the_pixel_noise_as_it_was():
    scene = Scene(np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.1], [0.0, 0.1, 0.9]] * 4))
    clean = uvservo.make("camera", "pinhole", noise_std_px=0.5)
    dirty = uvservo.make("camera", "pinhole", noise_std_px=0.5, outlier_fraction=0.3)
    out = []
    for cam in (clean, dirty, dirty):
        cam.reseed(7)
        out.append(np.array([cam.render(np.eye(4), scene).points for _ in range(50)]))
    np.testing.assert_array_equal(out[1], out[2])  # seeded
    moved = np.linalg.norm(out[1] - out[0], axis=2) > 1e-9
    assert 0.2 < moved.mean() < 0.4  # about 30 % of the points of every frame
    np.testing.assert_array_equal(out[1][~moved], out[0][~moved])  # the others carry the same noise
    with pytest.raises(uvservo.ConfigError, match="outlier_fraction"):
        uvservo.make("camera", "pinhole", outlier_fraction=1.0)


def test_noise_is_measured_at_teaching_and_recorded():
    config = uvservo.load_config(REFERENCE, ["run.progress=false", "camera.noise_std_px=0.5"])
    record = uvservo.Pipeline.from_config(config).run()
    assert record.noise_px == pytest.approx(0.5, rel=0.25)
    assert record.settings["teach_frames"] > 1 and record.settings["settle_steps"] == 10
    summary = record.summary()
    assert summary["image_noise_px"] == pytest.approx(record.noise_px)
    assert summary["explorations"] == len(record.explorations) <= 3
    assert summary["exploratory_travel_rad"] > 0


@pytest.mark.parametrize("noise", [0.5])
def test_f_converges_under_noise_with_at_most_three_exploration_episodes(noise):
    config = uvservo.load_config(REFERENCE, ["run.progress=false", f"camera.noise_std_px={noise}"])
    record = uvservo.Pipeline.from_config(config).run()
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 5e-3 and record.final_rotation_error_deg < 0.5
    assert len(record.explorations) <= 3 and not record.points_left_image


def test_requests_past_the_cap_are_declined_and_counted():
    config = uvservo.load_config(
        REFERENCE,
        ["run.progress=false", "camera.noise_std_px=0.5", "run.max_explorations=1", "estimator.health_max_relative_error=0.05",
         "run.max_iterations=60"],
    )
    record = uvservo.Pipeline.from_config(config).run()
    assert record.explorations == [0]
    assert record.declined_explorations, "a 5 % health threshold asks for exploration under noise"
    assert record.summary()["declined_explorations"] == len(record.declined_explorations)


def test_noise_free_runs_measure_no_noise():
    config = uvservo.load_config("examples/configs/trifocal_b.toml", ["run.progress=false"])
    record = uvservo.Pipeline.from_config(config).run(config.scenario)
    assert record.noise_px == 0.0
    assert record.settings["tolerance_px"] == 0.01 and record.settings["exploration_frames"] == 1
    assert record.converged



TWELVE = np.column_stack(
    [np.random.default_rng(5).uniform(-0.18, 0.18, 12), np.random.default_rng(6).uniform(-0.15, 0.15, 12),
     np.random.default_rng(7).uniform(0.85, 1.2, 12)]
)


def test_f_converges_with_twelve_points_and_ten_percent_wrong_correspondences():
    config = uvservo.load_config(
        REFERENCE,
        ["run.progress=false", "camera.noise_std_px=0.5", "camera.outlier_fraction=0.1", f"scenario.points_m={TWELVE.tolist()}"],
    )
    record = uvservo.Pipeline.from_config(config).run()
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 5e-3 and record.final_rotation_error_deg < 0.5
    assert len(record.explorations) <= 3
    inliers = np.asarray(record.inliers)
    assert inliers.shape == (len(record.q), 12)
    # about one point in ten of every frame is rejected
    assert 0.8 < inliers.mean() < 0.97


def test_ransac_resection_rejects_a_wrong_correspondence_that_least_squares_follows():
    from uvservo.math.projection import intrinsic_matrix, project_points
    from uvservo.math.transforms import euler_xyz_deg, make_transform

    K = intrinsic_matrix(800.0, 500.0, 500.0)
    poses = [make_transform(euler_xyz_deg(r), t) for r, t in
             (([0, 0, 0], [0, 0, 0]), ([-5, 4, 20], [0.05, -0.03, 0.1]), ([-3, 2, 10], [0.02, -0.01, 0.05]))]
    aux = [make_transform(euler_xyz_deg(r), t) @ poses[1] for r, t in (([1, 0, 0], [0.01, 0, 0]), ([0, 1, 0], [0, 0.01, 0]))]
    views = [project_points(K, T, TWELVE) for T in poses]
    aux_views = [project_points(K, T, TWELVE) for T in aux]
    current = views[2].copy()
    current[3] += [60.0, -40.0]  # a wrong correspondence
    values = {}
    for robust in ("ransac", "off"):
        feature = uvservo.make("projective_feature", "trifocal", robust=robust)
        feature.start(views[0], views[1], aux_views)
        clean = feature.compute(views[0], views[2], views[1])
        values[robust] = np.linalg.norm(feature.compute(views[0], current, views[1]) - clean)
        if robust == "ransac":
            assert feature.last_inliers.tolist() == [k != 3 for k in range(12)]
    assert values["ransac"] < 1e-6 < 1e-3 < values["off"]


def test_a_noisy_run_ends_at_the_mean_of_the_poses_its_convergence_test_averaged():
    config = uvservo.load_config(REFERENCE, ["run.progress=false", "camera.noise_std_px=0.5"])
    record = uvservo.Pipeline.from_config(config).run()
    assert record.converged, record.reason
    settle = record.settings["settle_steps"]
    assert settle == 10 and f"ended at the mean of their {settle} poses" in record.reason
    q = np.asarray(record.q)
    # the last observed step is taken where the robot went: the mean of the settle_steps poses before it
    np.testing.assert_allclose(q[-1], q[-1 - settle : -1].mean(axis=0), atol=1e-12)
    assert record.final_position_error_m < 5e-3 and record.final_rotation_error_deg < 0.5


def test_noise_free_runs_neither_average_their_last_poses_nor_lean_on_the_goal_jacobian():
    config = uvservo.load_config("examples/configs/trifocal_b.toml", ["run.progress=false"])
    free = uvservo.Pipeline.from_config(config).run(config.scenario)
    off = uvservo.load_config("examples/configs/trifocal_b.toml", ["run.progress=false", "run.goal_jacobian_px=none"])
    unblended = uvservo.Pipeline.from_config(off).run(off.scenario)
    assert "mean of their" not in free.reason
    np.testing.assert_array_equal(np.asarray(free.q), np.asarray(unblended.q))
