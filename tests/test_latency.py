"""Camera latency and dropped frames: fresh frames after every motion, the latency measured at teaching, views
paired with the joints of their capture, repeated frames never used twice."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.servo.latency import stable_fraction
from uvservo.servo.sensing import JointHistory
from uvservo.sim import simulate

from helpers import make_pipeline

CONFIGS = Path(__file__).resolve().parents[1] / "examples" / "configs"
REFERENCE = CONFIGS / "reference_kinematic.toml"
TRIFOCAL_B = CONFIGS / "trifocal_b.toml"
SCENARIO = ScenarioConfig(translation_m=(0.05, 0.03, -0.04), rotation_deg=(0.0, 0.0, 10.0))
#: continuous control at 30 Hz closing per frame what the config's 1 s step closes (benchmarks/latency_table.py)
CONTINUOUS = ["run.mode=continuous", f"run.dt_s={1 / 30!r}", "control.gain=6.0"]


def _run(path, sets, strip_timestamps=False):
    config = uvservo.load_config(path, ["run.progress=false", *sets])
    servo = uvservo.Pipeline.from_config(config).servo()
    if strip_timestamps:
        capture = servo.camera.capture
        servo.camera.capture = lambda: dataclasses.replace(capture(), timestamp_s=None)
    return simulate(servo, config.scenario), servo


@pytest.mark.parametrize("sets", [[], ["camera.noise_std_px=0.5", "camera.outlier_fraction=0.1"]])
def test_the_cameras_default_timing_runs_exactly_as_frames_without_timestamps(sets):
    sets = [*sets, "run.max_iterations=40"]
    plain, _ = _run(TRIFOCAL_B, sets, strip_timestamps=True)
    timed, _ = _run(TRIFOCAL_B, sets)
    assert len(plain.q) == len(timed.q)
    for a, b in zip(plain.q, timed.q):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(plain.points, timed.points):
        np.testing.assert_array_equal(a, b)
    assert plain.settings["tolerance_px"] == timed.settings["tolerance_px"]
    assert timed.settings["latency_frames"] == 0 and "latency_frames" not in plain.settings


@pytest.mark.parametrize("latency", [0, 1, 2, 3])
@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_the_latency_is_measured_at_teaching(latency, noise):
    sets = [f"camera.latency_frames={latency}", f"camera.noise_std_px={noise}", "run.max_iterations=1"]
    record, servo = _run(TRIFOCAL_B, sets)
    assert record.settings["latency_frames"] == latency, record.timing
    assert record.settings["frame_period_s"] == pytest.approx(1 / 30)
    assert record.settings["latency_s"] == pytest.approx(latency / 30)
    assert f"camera latency {latency} frames" in record.timing


@pytest.mark.parametrize("latency", [0, 2])
def test_without_dithered_views_the_latency_is_measured_at_the_first_motion(latency):
    sets = [f"camera.latency_frames={latency}", "run.noise_dither_pairs=0", "run.max_iterations=1"]
    record, _ = _run(TRIFOCAL_B, sets)
    assert record.settings["latency_frames"] == latency, record.timing


@pytest.mark.parametrize("latency", [2, 3])
def test_continuous_control_with_latency_converges_at_the_goal(latency):
    record, _ = _run(REFERENCE, [f"camera.latency_frames={latency}", *CONTINUOUS])
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 1e-3 and record.final_rotation_error_deg < 0.1
    assert record.settings["latency_frames"] == latency


def test_look_then_move_with_latency_waits_for_frames_after_each_command():
    record, servo = _run(REFERENCE, ["camera.latency_frames=2"])
    plain, _ = _run(REFERENCE, [])
    assert record.status == "converged", record.reason
    assert record.final_position_error_m < 1e-3
    # the same run as without latency: every view is one captured after the robot stood still
    assert record.iterations == plain.iterations
    np.testing.assert_allclose(record.q[-1], plain.q[-1], atol=1e-9)
    assert servo.sensing.skipped > 2 * record.iterations


def test_dropped_frames_do_not_inflate_the_measured_noise():
    sets = ["camera.noise_std_px=0.5", "run.max_iterations=1"]
    clean, _ = _run(TRIFOCAL_B, sets)
    dropping, servo = _run(TRIFOCAL_B, [*sets, "camera.drop_fraction=0.3"])
    assert dropping.noise_px == pytest.approx(clean.noise_px, rel=0.2)
    assert dropping.settings["tolerance_px"] == pytest.approx(clean.settings["tolerance_px"], rel=0.2)
    assert dropping.settings["latency_frames"] == 0
    assert servo.sensing.skipped > 0  # repeated frames were there, and left out


Broyden = type(uvservo.make("jacobian_estimators", "broyden"))


class StampedBroyden(Broyden):
    """Broyden's estimator noting the timestamp of the view behind every sample it is given."""

    sensing = None

    def reset(self, *a, **k):
        self.stamps = []
        super().reset(*a, **k)

    def update(self, q, s):
        self.stamps.append(self.sensing.timestamp_s)
        super().update(q, s)


@pytest.mark.parametrize("seed", [0, 4])
def test_a_repeated_frame_is_never_taken_as_a_new_sample(seed):
    camera = uvservo.make("cameras", "pinhole", drop_fraction=0.4)
    estimator = StampedBroyden()
    run = RunConfig(progress=False, max_iterations=80, mode="continuous", dt_s=1 / 30, seed=seed)
    pipeline = make_pipeline(run=run, camera=camera, estimator=estimator, control_params={"gain": 6.0, "beta": 0.5})
    servo = pipeline.servo()
    estimator.sensing = servo.sensing
    record = simulate(servo, SCENARIO)
    stamps = np.array(estimator.stamps)
    assert len(stamps) > 20
    # each sample from a frame of its own; the one exception is the explorer's: back where an exploration
    # began, it gives again the view it took there first
    assert np.sum(np.diff(stamps) == 0) <= len(record.explorations)
    assert servo.sensing.skipped > 0
    assert record.status in {"converged", "max_iterations"}, record.reason


def test_views_are_paired_with_the_joints_read_when_they_were_captured():
    history = JointHistory()
    for k in range(5):
        history.add(k / 30, np.full(2, float(k)))
    np.testing.assert_array_equal(history.at(2 / 30, 0.5 / 30), [2.0, 2.0])
    np.testing.assert_array_equal(history.at(2.4 / 30, 0.5 / 30), [2.0, 2.0])
    np.testing.assert_array_equal(history.at(-1.0), [0.0, 0.0])  # older than every reading: the first
    assert JointHistory().at(0.0) is None


def test_the_gain_allowed_under_latency_follows_the_delays_stability_bound():
    assert stable_fraction(0) == pytest.approx(1.0)
    for L in range(1, 6):
        a = stable_fraction(L)
        # e[k+1] = e[k] - a e[k-L] is stable at a and at twice a minus a little, unstable past 2a
        for gain, stable in ((a, True), (2 * a * 0.98, True), (2 * a * 1.05, False)):
            e = [1.0] * (L + 1)
            for _ in range(4000):
                e.append(e[-1] - gain * e[-1 - L])
            assert (abs(e[-1]) < 1e-3) == stable, (L, gain)


def test_a_teaching_recorded_at_the_goal_carries_the_latency_to_later_runs():
    from uvservo.sim import World

    config = uvservo.load_config(REFERENCE, ["run.progress=false", "camera.latency_frames=2", *CONTINUOUS])
    servo = uvservo.Pipeline.from_config(config).servo()
    world = World(servo.robot, servo.camera)
    goal = world.set_scenario(config.scenario)
    servo.camera.reseed(config.run.seed)
    world.place(goal.q_desired)
    recording = servo.record_goal()
    assert recording.timing["latency_frames"] == 2
    assert recording.timing["frame_period_s"] == pytest.approx(1 / 30)
    world.place(goal.q_start)
    teaching = servo.teaching_from(recording)
    assert teaching.latency["latency_frames"] == 2 and servo.sensing.latency_frames == 2
    record = servo.run(teaching)
    assert record.status == "converged", record.reason
    assert record.settings["latency_frames"] == 2 and "camera latency 2 frames" in record.timing
