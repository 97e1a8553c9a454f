"""A point hidden for a few steps: the other five hold the current camera by continuity."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import uvservo
from uvservo.errors import LostFeaturesError
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M
from uvservo.math.transforms import euler_xyz_deg, make_transform
from uvservo.sim import Scene

CAMERA = uvservo.make("cameras", "pinhole", focal_length_px=800)
SCENE = Scene(DEFAULT_TARGET_POINTS_M)


def view(rotation_deg, translation_m):
    return CAMERA.render(make_transform(euler_xyz_deg(rotation_deg), translation_m), SCENE).points


def started_feature(**params):
    feature = uvservo.make("projective_features", "trifocal", **params)
    initial, desired = view([0, 0, 0], [0, 0, 0]), view([5, -3, 40], [0.05, -0.04, 0.15])
    auxiliary = [view([2, 1, 20 * k], [0.02 * k, 0.01, 0.05]) for k in range(1, 4)]
    feature.start(initial, desired, auxiliary)
    return feature, initial, desired


@settings(derandomize=True, max_examples=25, deadline=None)
@given(hidden=st.integers(0, 5), roll=st.floats(-60.0, 60.0), z=st.floats(-0.1, 0.3))
def test_five_points_and_the_hidden_points_true_image_give_the_true_camera(hidden, roll, z):
    feature, initial, desired = started_feature()
    current = view([3.0, -2.0, roll], [0.02, -0.01, z])
    P_true = feature.frame.camera(current)
    visible = np.ones(6, dtype=bool)
    visible[hidden] = False
    partial = current.copy()
    partial[hidden] = np.nan
    P = feature.frame.camera_near(partial, visible, current[hidden])
    np.testing.assert_allclose(P, P_true, atol=1e-7)


def test_a_hidden_point_is_carried_where_the_last_camera_imaged_it():
    feature, initial, desired = started_feature()
    previous, current = view([1, 0, 10], [0.01, 0, 0.02]), view([1.2, 0, 10.5], [0.011, 0, 0.022])
    full = feature.compute(initial, current, desired)
    feature.compute(initial, previous, desired)
    step = np.linalg.norm(full - feature.compute(initial, previous, desired))
    partial = current.copy()
    partial[3] = np.nan
    held = feature.compute(initial, partial, desired)
    assert not feature.last_inliers[3] and feature.last_inliers.sum() == 5 and feature.hidden_steps == 1
    # the hidden point's prediction is off by its motion in one step, so the features are off by about a step
    assert np.linalg.norm(held - full) < 10 * step


def test_a_point_hidden_longer_than_max_hidden_steps_or_two_points_end_the_run():
    feature, initial, desired = started_feature(max_hidden_steps=3)
    feature.compute(initial, initial, desired)
    partial = initial.copy()
    partial[2] = np.nan
    for _ in range(3):
        feature.compute(initial, partial, desired)
    with pytest.raises(LostFeaturesError, match="for 4 steps running"):
        feature.compute(initial, partial, desired)
    feature.compute(initial, initial, desired)  # seen again: the count starts over
    assert feature.hidden_steps == 0
    partial[4] = np.nan
    with pytest.raises(LostFeaturesError, match=r"points \[2, 4\] are missing"):
        feature.compute(initial, partial, desired)
    off, initial, desired = started_feature(max_hidden_steps=0)
    off.compute(initial, initial, desired)
    one = initial.copy()
    one[2] = np.nan
    with pytest.raises(LostFeaturesError, match="for 1 steps running"):
        off.compute(initial, one, desired)
