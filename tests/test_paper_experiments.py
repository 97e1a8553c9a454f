"""The paper's experiments B-F with the reference pipeline (trifocal + least squares)."""

from pathlib import Path

import pytest

import uvservo
from uvservo import Pipeline

CONFIGS = Path(__file__).resolve().parents[1] / "examples" / "configs"


def run_config(name, *overrides):
    config = uvservo.load_config(CONFIGS / f"{name}.toml", ["run.progress=false", *overrides])
    return Pipeline.from_config(config).run(config.scenario)


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("trifocal_b", ()),
        ("trifocal_c", ()),
        ("trifocal_d", ()),
        ("trifocal_e", ()),
        ("trifocal_f", ()),  # beta = 0.05
        ("trifocal_f", ("control.beta=0",)),
    ],
    ids=["B", "C", "D", "E", "F-beta0.05", "F-beta0"],
)
def test_paper_experiment_converges(name, overrides):
    rec = run_config(name, *overrides)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-3
    assert rec.final_rotation_error_deg < 0.1
    assert not rec.points_left_image
    summary = rec.summary()
    assert summary["max_retreat_m"] is not None and summary["max_retreat_m"] >= 0.0
    if name == "trifocal_f":
        assert rec.max_retreat_m < 0.25


def test_f_with_constant_desired_jacobian_fails_and_says_why():
    """beta = 1 uses J_desired alone: the paper reports failure on the 170 deg motion."""
    rec = run_config("trifocal_f", "control.beta=1")
    assert not rec.converged
    assert rec.status in {"lost_features", "joint_limit", "diverged", "max_iterations"}
    assert rec.reason


@pytest.mark.parametrize("name", ["trifocal_e", "trifocal_f"])
def test_paper_rule_finds_four_zero_elements_on_e_and_f(name):
    """Rotation about and translation along the optical axis: the paper finds
    4 elements zero at both ends and servos on the other 23. The default rule
    keeps all 27, since every element moves under exploratory motions."""
    config = uvservo.load_config(CONFIGS / f"{name}.toml", ["run.progress=false", "feature.elements='endpoints'"])
    pipe = Pipeline.from_config(config)
    rec = pipe.run(config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.s_desired.shape == (23,)
    dropped = sorted(set(range(27)) - set(pipe.feature.selected.tolist()))
    # T_1^{33} and T_2^{33} (1-based, as the paper prints them) are among them
    assert {8, 17} <= set(dropped)
    assert run_config(name).s_desired.shape == (27,)


@pytest.mark.parametrize("name", ["trifocal_b", "trifocal_e"])
def test_per_step_six_point_method_converges(name):
    """The paper's per-step six-point estimate; it degenerates where the current
    view equals the initial one (the first step) and falls back to resection."""
    config = uvservo.load_config(CONFIGS / f"{name}.toml", ["run.progress=false", "feature.method='six-point'"])
    pipe = Pipeline.from_config(config)
    rec = pipe.run(config.scenario)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-3 and rec.final_rotation_error_deg < 0.1
    assert pipe.feature.fallbacks >= 1


@pytest.mark.parametrize("estimator, seed", [("least-squares", 0), ("least-squares", 1), ("robust", 1)])
def test_f_converges_with_half_pixel_noise(estimator, seed):
    rec = run_config("trifocal_f_noise", f"estimator.name='{estimator}'", f"run.seed={seed}")
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 5e-3
    assert rec.final_rotation_error_deg < 0.5
    assert not rec.points_left_image
    assert rec.max_retreat_m < 0.25


def test_f_converges_on_rendered_images():
    """Camera `rendered` draws marker discs; extractor `blobs` finds them again."""
    rec = run_config("trifocal_f_rendered")
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-3
    assert rec.final_rotation_error_deg < 0.1
    assert not rec.points_left_image


def test_pure_rotation_goal_is_rejected_with_the_reason():
    """Coincident initial and desired centres: the three-view features are undetermined."""
    rec = run_config("reference_kinematic", "scenario.translation_m=[0, 0, 0]", "scenario.rotation_deg=[0, 0, 30]")
    assert rec.status == "degenerate_geometry"
    assert "pure rotation" in rec.reason and rec.iterations == 0
    # image points do not need the frame
    rec = run_config("reference_kinematic", "scenario.translation_m=[0, 0, 0]", "scenario.rotation_deg=[0, 0, 30]",
                     "feature.name='image-points'", "run.path='none'")
    assert rec.status == "converged", rec.reason
