"""The shared Jacobian health tracker."""

import numpy as np
import pytest

from uvservo.estimation import JacobianHealth, jacobian_validity, relative_prediction_error


def test_relative_prediction_error():
    J = np.eye(3)
    assert relative_prediction_error(J, np.ones(3), np.ones(3)) == 0.0
    assert relative_prediction_error(J, np.ones(3), 2 * np.ones(3)) == pytest.approx(0.5)
    assert relative_prediction_error(J, np.ones(3), np.zeros(3)) == np.inf
    assert relative_prediction_error(J, np.zeros(3), np.zeros(3)) == 0.0


def test_validity():
    assert jacobian_validity(np.eye(3)) is None
    assert "not finite" in jacobian_validity(np.full((3, 3), np.nan))
    assert "all zero" in jacobian_validity(np.zeros((3, 3)))
    assert "rank 1 < 3" in jacobian_validity(np.ones((3, 3)))
    assert jacobian_validity(np.ones((3, 3)), min_rank=1) is None


def test_patience_streak_and_reset_on_good_sample():
    h = JacobianHealth(max_relative_error=0.5, patience=3)
    J = np.eye(2)
    h.start(J)
    bad, good = (np.ones(2), 3 * np.ones(2)), (np.ones(2), np.ones(2))
    for sample in (bad, bad, good, bad, bad):
        h.observe(J, *sample)
    assert not h.needs_exploration and h.error_streak == 2
    h.observe(J, *bad)
    assert h.needs_exploration and "3 consecutive" in h.reason
    # sticky until re-initialised
    h.observe(J, *good)
    assert h.needs_exploration
    h.start(J)
    assert not h.needs_exploration


def test_tiny_feature_steps_are_not_judged_and_check_can_be_disabled():
    h = JacobianHealth(min_feature_step=1e-6, patience=1)
    h.start(np.eye(2))
    assert h.observe(np.eye(2), np.ones(2), np.full(2, 1e-8)) is None
    assert not h.needs_exploration
    off = JacobianHealth(max_relative_error=None, patience=1)
    off.start(np.eye(2))
    assert off.observe(np.eye(2), np.ones(2), 10 * np.ones(2)) == pytest.approx(0.9)
    assert not off.needs_exploration


def test_invalid_estimate_rolls_back_to_last_good():
    h = JacobianHealth()
    J0 = np.eye(3)
    h.start(J0)
    J1 = 2 * np.eye(3)
    assert h.accept(J1) is J1
    out = h.accept(np.full((3, 3), np.inf))
    np.testing.assert_array_equal(out, J1)
    assert h.needs_exploration and "not finite" in h.reason
    # a rank drop below the trusted start is invalid; the start's own rank is the bar
    h2 = JacobianHealth()
    h2.start(np.diag([1.0, 1.0, 0.0]))
    assert h2.accept(np.diag([2.0, 1.0, 0.0])) is not None and not h2.needs_exploration
    np.testing.assert_array_equal(h2.accept(np.diag([1.0, 0.0, 0.0])), np.diag([2.0, 1.0, 0.0]))
    assert "rank 1 < 2" in h2.reason


def test_last_good_is_not_updated_during_a_failing_streak():
    h = JacobianHealth(patience=5)
    J0 = np.eye(2)
    h.start(J0)
    h.observe(J0, np.ones(2), 5 * np.ones(2))
    h.accept(3 * np.eye(2))
    np.testing.assert_array_equal(h.last_good, J0)


def test_condition_check():
    h = JacobianHealth(max_condition=1e6, patience=2)
    h.start(np.eye(2))
    h.observe_condition(1e3)
    h.observe_condition(np.inf)
    assert not h.needs_exploration
    h.observe_condition(1e9)
    assert h.needs_exploration and "condition" in h.reason


def test_start_rejects_unusable_estimate_and_bad_thresholds():
    with pytest.raises(ValueError, match="unusable"):
        JacobianHealth().start(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="patience must be an integer >= 1"):
        JacobianHealth(patience=0)
