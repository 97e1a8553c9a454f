"""Random goals beyond the paper's five motions (docs/random_goals.md).

Roll about the optical axis up to 180 deg, tilt up to 20 deg, translations of
tens of centimetres, the target in view at the goal. The reference pipeline
(reference_kinematic.toml) servos through the image-spiral path of intermediate goals
(``run.path = "image-spiral"``): straight to ``s_desired`` it converges on
only about two thirds of these goals (the camera retreats into joint limits
when a roll beyond 90 deg comes with a lateral translation; see the doc).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import uvservo
from uvservo import Pipeline
from uvservo.math.goals import DEFAULT_TRANSLATION_BOX_M, goal_in_view, random_goals, sample_goals
from uvservo.math.projection import intrinsic_matrix, project_points
from uvservo.math.scenario import DEFAULT_TARGET_POINTS_M, desired_camera_transform

CONFIG = Path(__file__).resolve().parents[1] / "examples" / "configs" / "reference_kinematic.toml"
OVERRIDES = ["run.progress=false"]
#: the first 60 goals of the 200-goal sweep in docs/random_goals.md
SEED, N_GOALS = 0, 60
MAX_RETREAT_M = 0.25


# ------------------------------------------------------------ the sampler


def _optical_axis(T):
    return T[:3, 2]


def test_sampler_is_seeded():
    a, b = sample_goals(50, seed=7), sample_goals(50, seed=7)
    np.testing.assert_array_equal(a.rotation_deg, b.rotation_deg)
    np.testing.assert_array_equal(a.translation_m, b.translation_m)
    assert a.attempts == b.attempts
    c = sample_goals(50, seed=8)
    assert not np.allclose(a.rotation_deg, c.rotation_deg)
    # the first goals of a longer draw are the same goals
    np.testing.assert_array_equal(sample_goals(20, seed=7).rotation_deg, a.rotation_deg[:20])


def test_sampler_ranges_and_rotation_decomposition():
    g = sample_goals(400, seed=3)
    assert len(g) == 400 and g.attempts >= 400
    assert np.all(np.abs(g.roll_deg) <= 180.0) and np.all((g.tilt_deg >= 0.0) & (g.tilt_deg <= 20.0))
    box = DEFAULT_TRANSLATION_BOX_M
    assert np.all((g.translation_m >= box[:, 0]) & (g.translation_m <= box[:, 1]))
    # the ranges are actually covered, not just respected
    assert np.sum(np.abs(g.roll_deg) > 150.0) > 40 and np.sum(g.tilt_deg > 15.0) > 80
    assert g.translation_m[:, 2].min() < -0.15 and g.translation_m[:, 2].max() > 0.35
    for i in range(0, 400, 37):
        T = desired_camera_transform(g.rotation_deg[i], g.translation_m[i], "camera", DEFAULT_TARGET_POINTS_M)
        # tilt is the angle between the optical axes; the roll is what remains about the axis
        tilt = np.degrees(np.arccos(np.clip(_optical_axis(T)[2], -1.0, 1.0)))
        assert tilt == pytest.approx(g.tilt_deg[i], abs=1e-6)
        a = np.radians(g.tilt_axis_deg[i])
        axis = np.array([np.cos(a), np.sin(a), 0.0])
        assert axis @ _optical_axis(T) == pytest.approx(0.0, abs=1e-9)  # tilted about an image-plane axis
        R_roll = (Rotation.from_rotvec(np.radians(g.tilt_deg[i]) * axis).inv() * Rotation.from_matrix(T[:3, :3])).as_matrix()
        roll = np.degrees(np.arctan2(R_roll[1, 0], R_roll[0, 0]))
        assert abs((roll - g.roll_deg[i] + 180.0) % 360.0 - 180.0) < 1e-6
        np.testing.assert_allclose(R_roll[:, 2], [0.0, 0.0, 1.0], atol=1e-9)


@pytest.mark.parametrize("pivot", ["camera", "target"])
def test_sampled_goals_see_the_whole_target(pivot):
    K = intrinsic_matrix(800.0, 500.0, 500.0)
    for goal in random_goals(100, seed=11, pivot=pivot):
        assert goal.pivot == pivot
        T = desired_camera_transform(goal.rotation_deg, goal.translation_m, goal.pivot, DEFAULT_TARGET_POINTS_M)
        uv = project_points(K, T, DEFAULT_TARGET_POINTS_M)
        assert np.all((uv >= 50.0) & (uv <= 950.0)), uv
        depth = (DEFAULT_TARGET_POINTS_M - T[:3, 3]) @ T[:3, 2]
        assert np.all(depth >= 0.35)


def test_view_test_rejects_points_outside_behind_or_too_near():
    eye = np.eye(4)
    assert goal_in_view(eye, DEFAULT_TARGET_POINTS_M)
    assert not goal_in_view(eye, DEFAULT_TARGET_POINTS_M, margin_px=400.0)
    near = eye.copy()
    near[2, 3] = 0.55  # the nearest point (z = 0.85) is 0.30 m away
    assert not goal_in_view(near, DEFAULT_TARGET_POINTS_M)
    behind = eye.copy()
    behind[:3, :3] = np.diag([1.0, -1.0, -1.0])
    assert not goal_in_view(behind, DEFAULT_TARGET_POINTS_M)


def test_sampler_rejects_bad_parameters():
    with pytest.raises(ValueError, match="max_tilt_deg"):
        sample_goals(1, seed=0, max_tilt_deg=95.0)
    with pytest.raises(ValueError, match="translation_box_m"):
        sample_goals(1, seed=0, translation_box_m=[[0.1, -0.1], [0, 0], [0, 0]])
    with pytest.raises(ValueError, match="in view after"):
        sample_goals(3, seed=0, margin_px=450.0, max_attempts=50)


# ------------------------------------------------------------ the reference pipeline on them


@pytest.fixture(scope="module")
def records():
    config = uvservo.load_config(CONFIG, OVERRIDES)
    pipeline = Pipeline.from_config(config)
    return [pipeline.run(goal) for goal in random_goals(N_GOALS, SEED)]


def _describe(i, rec):
    return f"goal {i}: {rec.status} after {rec.iterations} iterations, retreat {rec.max_retreat_m:.3f} m ({rec.reason})"


@pytest.mark.slow
def test_reference_pipeline_converges_on_95_percent_of_reachable_random_goals(records):
    reachable = [(i, r) for i, r in enumerate(records) if r.status != "unreachable"]
    assert len(reachable) >= 0.8 * len(records)
    ok = [r.converged and not r.points_left_image and r.max_retreat_m < MAX_RETREAT_M for _, r in reachable]
    failures = "\n".join(_describe(i, r) for (i, r), good in zip(reachable, ok) if not good)
    assert np.mean(ok) >= 0.95, failures


@pytest.mark.slow
def test_converged_random_goals_keep_points_in_view_and_do_not_retreat(records):
    for i, rec in enumerate(records):
        if not rec.converged:
            continue
        assert not rec.points_left_image, _describe(i, rec)
        assert rec.max_retreat_m < MAX_RETREAT_M, _describe(i, rec)
        assert rec.final_position_error_m < 1e-3, _describe(i, rec)
        assert rec.final_rotation_error_deg < 0.1, _describe(i, rec)
