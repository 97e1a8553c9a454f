"""The five Jacobian estimator components through the JacobianEstimator interface."""

import numpy as np
import pytest

from uvservo.errors import ConfigError, SingularJacobianError
from uvservo.interfaces import JacobianEstimator

from estimation_helpers import (
    ESTIMATORS,
    RECOVERY_TOL,
    explore_and_initialize,
    linear_map,
    make_estimator,
    random_walk,
)


def test_class_and_config_names(estimator_name):
    cls, _ = ESTIMATORS[estimator_name]
    assert issubclass(cls, JacobianEstimator)
    assert cls.Config.__name__ == f"{cls.__name__}Config"
    assert cls.__name__.endswith("JacobianEstimator")


@pytest.mark.parametrize("M", [27, 12])
def test_recovers_linear_map(estimator_name, M):
    f, A = linear_map(seed=M, M=M, n=6)
    rng = np.random.default_rng(100 + M)
    est = make_estimator(estimator_name)
    est.reset(6, M)
    q = np.zeros(6)
    assert est.needs_exploration(q)
    J_seed = A + 0.3 * rng.normal(size=A.shape)  # a perturbed exploratory Jacobian
    explore_and_initialize(est, f, q, J_seed=J_seed)
    assert not est.needs_exploration(q)
    np.testing.assert_array_equal(est.jacobian(q), J_seed)
    q = random_walk(est, f, q, rng, steps=300)
    J = est.jacobian(q)
    assert J.shape == (M, 6)
    assert np.abs(J - A).max() < RECOVERY_TOL[estimator_name]
    assert not est.needs_exploration(q)


def test_jacobian_before_initialize_raises(estimator_name):
    est = make_estimator(estimator_name)
    est.reset(6, 12)
    est.update(np.zeros(6), np.zeros(12))
    assert est.needs_exploration(np.zeros(6))
    with pytest.raises(SingularJacobianError, match="initialize"):
        est.jacobian(np.zeros(6))


def test_calls_before_reset_raise(estimator_name):
    est = make_estimator(estimator_name)
    with pytest.raises(RuntimeError, match=r"reset\(n_joints, n_features\)"):
        est.update(np.zeros(6), np.zeros(12))


def test_bad_shapes_name_expected_shape(estimator_name):
    f, A = linear_map(0, 12, 6)
    est = make_estimator(estimator_name)
    est.reset(6, 12)
    explore_and_initialize(est, f, np.zeros(6))
    name = type(est).__name__
    with pytest.raises(ValueError, match=rf"{name}.update: q must have shape \(6,\), got \(5,\)"):
        est.update(np.zeros(5), np.zeros(12))
    with pytest.raises(ValueError, match=r"s must have shape \(12,\), got \(27,\)"):
        est.update(np.zeros(6), np.zeros(27))
    with pytest.raises(ValueError, match=r"s must be finite"):
        est.update(np.zeros(6), np.full(12, np.nan))
    with pytest.raises(ValueError, match=r"jacobian: q must have shape \(6,\), got \(6, 1\)"):
        est.jacobian(np.zeros((6, 1)))
    with pytest.raises(ValueError, match=r"needs_exploration: q must have shape \(6,\)"):
        est.needs_exploration(np.zeros(7))
    with pytest.raises(ValueError, match=r"J must have shape \(12, 6\), got \(6, 12\)"):
        est.initialize(np.zeros(6), np.zeros(12), np.zeros((6, 12)))
    with pytest.raises(SingularJacobianError, match="finite and nonzero"):
        est.initialize(np.zeros(6), np.zeros(12), np.zeros((12, 6)))
    with pytest.raises(ValueError, match="n_joints must be an integer >= 1"):
        est.reset(0, 12)


def test_sudden_change_of_map_triggers_exploration(estimator_name):
    M = 12
    f, A = linear_map(1, M, 6)
    f2, A2 = linear_map(2, M, 6)
    rng = np.random.default_rng(5)
    est = make_estimator(estimator_name)
    est.reset(6, M)
    q = np.zeros(6)
    explore_and_initialize(est, f, q)
    q = random_walk(est, f, q, rng, steps=60)
    assert not est.needs_exploration(q)
    for step in range(10):
        q = random_walk(est, f2, q, rng, steps=1)
        if est.needs_exploration(q):
            break
    assert est.needs_exploration(q), "a changed map went unnoticed"
    assert step + 1 <= est.config.health_patience + 2
    assert "prediction error" in est.health.reason
    # re-exploration at the new map clears the request; the estimate then follows the new map
    explore_and_initialize(est, f2, q)
    assert not est.needs_exploration(q)
    q = random_walk(est, f2, q, rng, steps=200)
    assert not est.needs_exploration(q)
    assert np.abs(est.jacobian(q) - A2).max() < RECOVERY_TOL[estimator_name]


def test_health_check_can_be_disabled(estimator_name):
    f, _ = linear_map(1, 12, 6)
    f2, _ = linear_map(2, 12, 6)
    est = make_estimator(estimator_name, health_max_relative_error=None)
    est.reset(6, 12)
    q = np.zeros(6)
    explore_and_initialize(est, f, q)
    q = random_walk(est, f2, q, np.random.default_rng(0), steps=20)
    assert not est.needs_exploration(q)


def test_config_is_validated(estimator_name):
    cls, _ = ESTIMATORS[estimator_name]
    with pytest.raises(ConfigError, match="unknown key 'health_patiense'; did you mean 'health_patience'"):
        cls(health_patiense=3)
    with pytest.raises(ConfigError, match="health_patience"):
        cls(health_patience=0)
    assert cls().config == cls.Config()


@pytest.mark.parametrize(
    "name, params, key",
    [
        ("least-squares", {"radius_rad": 0.0}, "radius_rad"),
        ("least-squares", {"memory_size": 10, "min_neighbours": 10}, "min_neighbours"),
        ("robust", {"loss": "cauchy"}, "loss"),
        ("robust", {"irls_iterations": 0}, "irls_iterations"),
        ("broyden", {"alpha": 2.0}, "alpha"),
        ("rls", {"forgetting": 1.5}, "forgetting"),
        ("kalman", {"measurement_variance": 0.0}, "measurement_variance"),
        ("kalman", {"covariance": "diagonal"}, "covariance"),
    ],
)
def test_invalid_parameters_name_the_key(name, params, key):
    with pytest.raises(ConfigError, match=key):
        make_estimator(name, **params)


@pytest.mark.parametrize("name", ["least-squares", "robust"])
def test_memory_must_hold_n_plus_one_samples(name):
    est = make_estimator(name, memory_size=6, min_neighbours=3)
    with pytest.raises(ConfigError, match=r"memory_size must be >= n_joints \+ 1 = 7 for 6 joints, got 6"):
        est.reset(6, 12)


@pytest.mark.parametrize("name", ["least-squares", "robust"])
def test_path_samples_keep_the_prior_in_unexcited_directions(name):
    """Samples along a line excite one direction: exact there, the exploratory prior elsewhere."""
    M = 27
    f, A = linear_map(3, M, 6)
    rng = np.random.default_rng(9)
    est = make_estimator(name, radius_rad=0.5, regularization_rad2=0.0)
    est.reset(6, M)
    J_seed = A + 0.3 * rng.normal(size=A.shape)
    q0 = np.zeros(6)
    # seed without exploratory samples in memory, so only the line is seen
    est.initialize(q0, f(q0), J_seed)
    u = rng.normal(size=6)
    u /= np.linalg.norm(u)
    for t in np.linspace(0.002, 0.05, 25):
        est.update(q0 + t * u, f(q0 + t * u))
    q = q0 + 0.05 * u
    J = est.jacobian(q)
    V = np.linalg.svd(u[None, :])[2][1:].T
    np.testing.assert_allclose(J @ u, A @ u, atol=1e-9)
    np.testing.assert_allclose(J @ V, J_seed @ V, atol=1e-9)
    assert est.last_diagnostics.condition == np.inf


def test_robust_estimator_ignores_30_percent_outliers_and_least_squares_does_not():
    M = 27
    f, A = linear_map(4, M, 6)

    def corrupt(rng, s):
        return s + 5.0 * rng.normal(size=s.size) if rng.random() < 0.3 else s

    errors = {}
    for name in ("least-squares", "robust"):
        rng = np.random.default_rng(11)
        est = make_estimator(name, health_max_relative_error=None)
        est.reset(6, M)
        q = np.zeros(6)
        explore_and_initialize(est, f, q, J_seed=A + 0.3 * rng.normal(size=A.shape))
        q = random_walk(est, f, q, rng, steps=20, outliers=corrupt)
        worst = 0.0
        for _ in range(280):  # the estimate must stay clean all along, not just at the end
            q = random_walk(est, f, q, rng, steps=1, outliers=corrupt)
            worst = max(worst, np.abs(est.jacobian(q) - A).max())
        errors[name] = worst
    assert errors["robust"] < 1e-6
    assert errors["least-squares"] > 1.0
    assert errors["least-squares"] > 1e5 * errors["robust"]


@pytest.mark.parametrize("loss", ["huber", "tukey"])
def test_robust_losses_with_outliers(loss):
    M = 12
    f, A = linear_map(6, M, 6)
    rng = np.random.default_rng(12)
    est = make_estimator("robust", loss=loss, irls_iterations=50, health_max_relative_error=None)
    est.reset(6, M)
    q = np.zeros(6)
    explore_and_initialize(est, f, q)

    def corrupt(rng, s):
        return s + 5.0 * rng.normal(size=s.size) if rng.random() < 0.3 else s

    q = random_walk(est, f, q, rng, steps=150, outliers=corrupt)
    tol = 1e-6 if loss == "tukey" else 0.05
    assert np.abs(est.jacobian(q) - A).max() < tol


@pytest.mark.parametrize("name", ["least-squares", "robust"])
def test_jacobian_away_from_the_newest_sample_fits_an_affine_model(name):
    f, A = linear_map(7, 12, 6)
    rng = np.random.default_rng(13)
    est = make_estimator(name)
    est.reset(6, 12)
    q = np.zeros(6)
    explore_and_initialize(est, f, q)
    q = random_walk(est, f, q, rng, steps=100)
    np.testing.assert_allclose(est.jacobian(q + 0.01), A, atol=1e-9)


def test_reexploration_drops_stale_samples():
    f, _ = linear_map(1, 12, 6)
    f2, _ = linear_map(2, 12, 6)
    rng = np.random.default_rng(14)
    est = make_estimator("least-squares")
    est.reset(6, 12)
    q = np.zeros(6)
    explore_and_initialize(est, f, q)
    q = random_walk(est, f, q, rng, steps=50)
    while not est.needs_exploration(q):
        q = random_walk(est, f2, q, rng, steps=1)
    before = len(est.memory)
    explore_and_initialize(est, f2, q)
    # the 7 exploratory samples (base + one per joint) and the base again from initialize
    assert len(est.memory) == 8 < before


def test_kalman_shared_and_full_covariance_agree():
    f, A = linear_map(8, 12, 6)
    out = []
    for cov in ("shared", "full"):
        rng = np.random.default_rng(15)
        est = make_estimator("kalman", covariance=cov, process_variance=1e-4, measurement_variance=1e-2)
        est.reset(6, 12)
        q = np.zeros(6)
        explore_and_initialize(est, f, q, J_seed=A + rng.normal(size=A.shape))
        noisy = lambda q: f(q) + 0.05 * rng.normal(size=12)  # noqa: E731
        random_walk(est, noisy, q, rng, steps=30)
        out.append((est.jacobian(q), est.covariance_matrix()))
    np.testing.assert_allclose(out[0][0], out[1][0], atol=1e-9)
    np.testing.assert_allclose(out[0][1], out[1][1], atol=1e-12)


def test_non_finite_update_rolls_back():
    # a huge step makes the Broyden update overflow: the last good estimate stays in use
    f, A = linear_map(0, 12, 6)
    est = make_estimator("broyden")
    est.reset(6, 12)
    q = np.zeros(6)
    explore_and_initialize(est, f, q)
    J_good = est.jacobian(q)
    with np.errstate(over="ignore", invalid="ignore"):
        est.update(q + 1e-3, np.full(12, 1e308))
    np.testing.assert_array_equal(est.jacobian(q), J_good)
    assert est.needs_exploration(q) and "not finite" in est.health.reason


def test_robust_estimator_with_noise_and_outliers_does_not_lock_up():
    """The scale cap must follow noisy inliers, not freeze on exact small fits."""
    M = 12
    f, A = linear_map(9, M, 6)
    rng = np.random.default_rng(16)
    est = make_estimator("robust", health_max_relative_error=None, radius_rad=0.15)
    est.reset(6, M)
    q = np.zeros(6)
    explore_and_initialize(est, f, q)

    def corrupt(rng, s):
        s = s + 1e-4 * rng.normal(size=s.size)
        return s + 5.0 * rng.normal(size=s.size) if rng.random() < 0.3 else s

    q = random_walk(est, f, q, rng, steps=300, outliers=corrupt)
    d = est.last_diagnostics
    assert np.abs(est.jacobian(q) - A).max() < 0.05
    assert d.weights.mean() > 0.4  # inliers are kept, not all rejected
