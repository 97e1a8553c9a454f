"""The servo loop: convergence, non-convergence and faults stop the robot safely."""

import numpy as np
import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.errors import DegenerateGeometryError

from helpers import CommandLog, make_pipeline

B = ScenarioConfig(translation_m=(0.054, 0.054, -0.054))


def test_free_camera_experiment_b_converges():
    rec = make_pipeline().run(B)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-3
    assert rec.final_rotation_error_deg < 0.1
    assert not rec.points_left_image
    assert np.allclose(rec.qdot[-1], 0.0)


def test_puma560_experiment_b_converges():
    """Issue acceptance: experiment B on the kinematic PUMA, image points + Broyden."""
    rec = make_pipeline(robot="puma560").run(B)
    assert rec.status == "converged", rec.reason
    assert rec.final_position_error_m < 1e-3
    assert rec.final_rotation_error_deg < 0.1
    assert rec.max_retreat_m < 0.05
    summary = rec.summary()
    for key in ("converged", "iterations", "final_feature_error", "status", "final_position_error_m",
                "final_rotation_error_deg", "max_retreat_m", "points_left_image", "mean_step_time_s", "config"):
        assert key in summary
    assert summary["config"]["robot"]["name"] == "puma560"
    assert summary["config"]["control"]["gain"] == 0.2


def test_max_iterations_is_reported():
    rec = make_pipeline(run=RunConfig(progress=False, max_iterations=3)).run(B)
    assert rec.status == "max_iterations"
    assert not rec.converged
    assert rec.iterations == 3
    assert "3 iterations" in rec.reason


def test_unreachable_goal():
    robot = uvservo.make("robots", "free-camera", translation_limit_m=0.01)
    rec = make_pipeline(robot=robot).run(B)
    assert rec.status == "unreachable"
    assert rec.iterations == 0


class FailingFeature(uvservo.ProjectiveFeature):
    """image-points that raise a given exception from the k-th call of compute on."""

    Config = uvservo.make("projective_features", "image-points").Config

    def __init__(self, fail_at, exc):
        super().__init__()
        self.inner = uvservo.make("projective_features", "image-points")
        self.calls = 0
        self.fail_at = fail_at
        self.exc = exc
        self.armed = False

    def start(self, initial, desired, auxiliary=()):
        self.armed = False
        return self.inner.start(initial, desired, auxiliary)

    def compute(self, initial, current, desired):
        if self.armed:
            self.calls += 1
            if self.calls >= self.fail_at:
                raise self.exc
        return self.inner.compute(initial, current, desired)


def _run_with_fault(exc, fail_at=15):
    feature = FailingFeature(fail_at, exc)
    pipe = make_pipeline(feature=feature)
    log = CommandLog(pipe.robot)
    servo = pipe.servo()
    original_run = servo.run

    def run(teaching, on_step=None):
        feature.armed = True  # fail during the loop, not while teaching
        return original_run(teaching, on_step=on_step)

    servo.run = run
    pipe.servo = lambda: servo
    rec = pipe.run(B)
    return rec, log, pipe


def test_fault_mid_run_stops_with_zero_velocity():
    rec, log, pipe = _run_with_fault(DegenerateGeometryError("collinear points in the current view"))
    assert rec.status == "degenerate_geometry"
    assert "collinear" in rec.reason
    assert 0 < rec.iterations < 10
    # the last command the robot received is zero, and the record says so
    assert np.allclose(log.commands[-1], 0.0)
    assert np.allclose(rec.qdot[-1], 0.0)
    assert all(np.all(np.isfinite(c)) for c in log.commands)


def test_ctrl_c_stops_and_keeps_the_record(tmp_path):
    rec, log, _ = _run_with_fault(KeyboardInterrupt(), fail_at=12)
    assert rec.status == "interrupted"
    assert np.allclose(log.commands[-1], 0.0)
    rec.save(tmp_path)
    assert (tmp_path / "summary.json").exists() and (tmp_path / "record.npz").exists()
    data = np.load(tmp_path / "record.npz")
    assert data["q"].shape[0] == len(rec.q)


class NaNControl(uvservo.ControlLaw):
    Config = uvservo.make("control_laws", "proportional").Config

    def velocity(self, s, s_desired, J, J_desired):
        return np.full(J.shape[1], np.nan)


def test_nan_command_is_never_sent():
    pipe = make_pipeline(control=NaNControl())
    log = CommandLog(pipe.robot)
    rec = pipe.run(B)
    assert rec.status == "component_error"  # the law's fault, not the scene's
    assert "the control law NaNControl returned from velocity()" in rec.reason
    assert "NaN at 6 of its 6 elements" in rec.reason and "expected a finite joint velocity of shape (6,)" in rec.reason
    assert all(np.all(np.isfinite(c)) for c in log.commands)
    assert np.allclose(log.commands[-1], 0.0)


def test_lost_points_stop_the_run():
    # the goal looks at the target from so close that points leave the image
    rec = make_pipeline().run(ScenarioConfig(translation_m=(0.0, 0.0, 0.8)))
    assert rec.status == "lost_features"
    assert "not visible in the desired view" in rec.reason


def test_record_arrays_and_summary_roundtrip(tmp_path):
    import json

    rec = make_pipeline().run(B)
    rec.save(tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "converged"
    assert summary["config"]["scenario"]["translation_m"] == [0.054, 0.054, -0.054]
    data = np.load(tmp_path / "record.npz")
    K = len(rec.q)
    assert data["q"].shape == (K, 6)
    assert data["points"].shape == (K, 6, 2)
    assert data["true_T_world_cam"].shape == (K, 4, 4)
    for key in ("t_s", "q", "points", "qdot", "s", "s_goal", "error", "step_time_s", "path_t"):
        assert data[key].shape[0] == K, key
    np.testing.assert_allclose(data["t_s"], np.arange(K) * 1.0)
    np.testing.assert_allclose(data["s_goal"][:-1], np.broadcast_to(rec.s_desired, data["s_goal"][:-1].shape))
    assert data["qdot"].shape == (K, 6)
    assert data["error"].shape == data["s"].shape
    assert "J" not in data  # only with run.record_jacobian


def test_the_jacobian_used_at_each_step_can_be_recorded():
    rec = make_pipeline(run=RunConfig(progress=False, max_iterations=300, record_jacobian=True)).run(B)
    assert rec.status == "converged"
    J = np.asarray(rec.J)
    assert J.shape == (len(rec.q), len(rec.s_desired), 6)
    assert np.all(np.isfinite(J[:-1])) and np.all(np.isnan(J[-1]))


def test_reference_jacobian_error_is_recorded_per_step():
    """eq. 7-9: with record_reference_jacobian the run keeps nu = ||J_R - J||_F per step."""
    rec = make_pipeline(run=RunConfig(progress=False, max_iterations=300, record_reference_jacobian=True)).run(B)
    assert rec.status == "converged"
    # one entry per observed step; the last step sent no command and measured none
    assert len(rec.nu) == len(rec.q) == rec.iterations + 1
    nu = np.array(rec.nu[:-1])
    assert np.all(np.isfinite(nu)) and np.isnan(rec.nu[-1])
    # the first estimate is the exploratory Jacobian itself
    assert nu[0] < 1e-6 * np.linalg.norm(rec.s[0])
    assert rec.summary()["final_jacobian_error_nu"] == pytest.approx(nu[-1])


class CorruptedOnce(uvservo.load("jacobian_estimators", "broyden")):
    """Broyden whose estimate is flipped once, right after the first exploration."""

    def __init__(self):
        super().__init__(health_max_relative_error=None)
        self.corrupted = False

    def update(self, q, s):
        super().update(q, s)
        if self._J is not None and not self.corrupted:
            self._J = -self._J
            self.corrupted = True

    def reset(self, n_joints, n_features):
        super().reset(n_joints, n_features)
        self.corrupted = False


@pytest.mark.parametrize("explore", [False, True])
def test_explore_on_error_growth_recovers_a_bad_estimate(explore):
    run = RunConfig(progress=False, max_iterations=400, explore_on_error_growth=explore)
    # small steps: the wrong one does not lose the points, it only makes the error grow
    control = {"gain": 0.2, "beta": 0.0, "max_joint_speed_rad_s": 0.01}
    rec = make_pipeline(estimator=CorruptedOnce(), run=run, control_params=control).run(B)
    assert rec.status == "converged", rec.reason
    errors = [np.linalg.norm(e) for e in rec.error]
    grown = [k for k in range(1, len(errors)) if errors[k] > errors[k - 1]]
    assert grown, "the flipped estimate should make the error grow"
    if explore:
        # re-measured at the first step where the error grew
        assert grown[0] in rec.explorations
    else:
        assert rec.explorations == [0]
