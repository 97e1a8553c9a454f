"""The loop's fault path: the robot always stops, fully, and the record always comes back.

Signals are real (``os.kill`` from a timer thread) and land while
``robot.stop()`` runs; a test that would lose the record to a
KeyboardInterrupt fails instead of ending the session.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.cli import main
from uvservo.errors import ConfigError, DegenerateGeometryError
from uvservo.registry import default_registry

from helpers import CommandLog, make_pipeline

B = ScenarioConfig(translation_m=(0.054, 0.054, -0.054))
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "configs"
FreeCamera = uvservo.load("robots", "free-camera")
ImagePoints = uvservo.load("projective_features", "image-points")

#: how long a slow stop takes, s ("over a second"), and when into it the signal lands
SLOW_STOP_S, SIGNAL_AFTER_S = 1.1, 0.3


class SlowStopRobot(FreeCamera):
    """A free camera whose stop() takes over a second (a real arm's brake), raising at its end when ``fail``."""

    fail = False
    signal_during_stop: int | None = signal.SIGINT

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.stops_begun = self.stops_completed = 0

    def stop(self):
        self.stops_begun += 1
        if self.signal_during_stop is not None:
            threading.Timer(SIGNAL_AFTER_S, os.kill, (os.getpid(), self.signal_during_stop)).start()
        deadline = time.monotonic() + SLOW_STOP_S
        while time.monotonic() < deadline:  # a signal's handler runs between these sleeps
            time.sleep(0.01)
        if self.fail:
            raise RuntimeError("the brake did not engage")
        super().stop()
        self.stops_completed += 1


def _run(pipe, scenario=B):
    try:
        return pipe.run(scenario)
    except KeyboardInterrupt:
        pytest.fail("the signal during robot.stop() escaped the run: the record was lost")


def test_sigint_during_a_slow_stop_at_the_normal_end_waits_for_the_stop_and_keeps_the_record():
    robot = SlowStopRobot()
    pipe = make_pipeline(robot=robot, run=RunConfig(progress=False, max_iterations=3))
    log = CommandLog(robot)
    rec = _run(pipe)
    assert robot.stops_begun == robot.stops_completed == 1  # the stop ran to its end
    assert np.allclose(log.commands[-1], 0.0)
    assert rec.status == "interrupted"
    assert "while the robot stopped (the stop was completed first)" in rec.reason
    assert "the run had ended: max_iterations" in rec.reason
    assert rec.iterations == 3 and len(rec.q) == 4 == len(rec.qdot) == len(rec.T_world_cam)


class FaultingFeature(ImagePoints):
    """image-points that raises a geometry fault on the 20th computation of the loop (after the first exploration)."""

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.calls, self.armed = 0, False

    def compute(self, initial, current, desired):
        if self.armed:
            self.calls += 1
            if self.calls == 20:
                raise DegenerateGeometryError("collinear points")
        return super().compute(initial, current, desired)


def _armed_in_the_loop(pipe, feature):
    servo = pipe.servo()
    original = servo.run

    def run(teaching, on_step=None):
        feature.armed = True
        return original(teaching, on_step=on_step)

    servo.run = run
    pipe.servo = lambda: servo
    return pipe


@pytest.mark.parametrize("fail", [False, True], ids=["slow stop", "slow failing stop"])
def test_sigint_during_the_stop_on_the_fault_path_keeps_the_record(fail):
    robot = SlowStopRobot()
    robot.fail = fail
    feature = FaultingFeature()
    pipe = _armed_in_the_loop(make_pipeline(robot=robot, feature=feature), feature)
    log = CommandLog(robot)
    rec = _run(pipe)
    assert robot.stops_begun == 1
    assert rec.status == "interrupted", rec.reason
    assert "collinear points" in rec.reason  # why the run had ended is kept
    assert rec.iterations > 0 and len(rec.q) == len(rec.qdot) == rec.iterations + 1
    assert np.allclose(log.commands[-1], 0.0)  # stopped: by stop(), or by zero velocity when it failed
    if fail:
        assert "stopping the robot failed: RuntimeError: the brake did not engage" in rec.reason
        assert "zero velocity was commanded instead" in rec.reason
    else:
        assert robot.stops_completed == 1


class RaisingStopRobot(FreeCamera):
    """A robot whose stop() raises what it is given, without stopping."""

    raises: BaseException = SystemExit(4)

    def stop(self):
        raise self.raises


@pytest.mark.parametrize("exc", [SystemExit(4), KeyboardInterrupt(), RuntimeError("bus off")], ids=lambda e: type(e).__name__)
def test_a_stop_that_raises_anything_is_recorded_and_zero_velocity_sent(exc):
    robot = RaisingStopRobot()
    robot.raises = exc
    log = CommandLog(robot)
    rec = make_pipeline(robot=robot, run=RunConfig(progress=False, max_iterations=4)).run(B)
    assert rec.status == "max_iterations"
    assert f"stopping the robot failed: {type(exc).__name__}" in rec.reason
    assert np.allclose(log.commands[-1], 0.0) and rec.iterations == 4


def test_a_signal_while_the_fault_is_being_recorded_still_stops_the_robot():
    """A Ctrl-C inside the fault path itself (here: while the log writes the traceback) stops the robot too."""
    import logging

    class Boom(ImagePoints):
        armed = False

        def compute(self, initial, current, desired):
            if self.armed:
                raise ValueError("a plugin bug")
            return super().compute(initial, current, desired)

    class Interrupting(logging.Handler):
        def emit(self, record):
            raise KeyboardInterrupt

    feature = Boom()
    pipe = _armed_in_the_loop(make_pipeline(feature=feature), feature)
    log = CommandLog(pipe.robot)
    handler = Interrupting(level=logging.ERROR)
    logger = logging.getLogger("uvservo.servo")
    logger.addHandler(handler)
    try:
        rec = _run(pipe)
    finally:
        logger.removeHandler(handler)
    assert rec.status == "interrupted"
    assert np.allclose(log.commands[-1], 0.0)
    assert len(rec.q) == len(rec.qdot)


@pytest.fixture
def slow_stop_robot():
    reg = default_registry()
    reg.register("robots", "slow-stop-test-robot", SlowStopRobot)
    yield "slow-stop-test-robot"
    reg._extra["robots"].pop("slow-stop-test-robot", None)
    reg._classes.pop(("robots", "slow-stop-test-robot"), None)


def test_cli_writes_the_record_of_a_run_whose_slow_stop_was_hit_by_sigint(tmp_path, capsys, slow_stop_robot):
    text = (EXAMPLES / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', f'name = "{slow_stop_robot}"')
    config = tmp_path / "config.toml"
    config.write_text(text)
    out = tmp_path / "out"
    code = main(["run", str(config), "--out", str(out), "--set", "run.progress=false", "--set", "run.max_iterations=3"])
    captured = capsys.readouterr()
    assert "nothing was written" not in captured.err
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["iterations"] == 3
    assert np.load(out / "record.npz")["q"].shape[0] == 4


# ---------------------------------------------------------------- issue 18, #14: a ConfigError at run start


def test_a_config_error_of_a_component_at_run_start_is_raised_after_the_robot_stopped():
    estimator = uvservo.make("jacobian_estimators", "calibrated-ibvs", desired_depths_m=[0.5, 0.5, 0.5])
    pipe = make_pipeline(robot="puma560", estimator=estimator, control_params={"gain": 0.2, "beta": 0.0})
    log = CommandLog(pipe.robot)
    with pytest.raises(ConfigError, match="desired_depths_m gives 3 depths, but the image has 6 points"):
        pipe.run(B)
    assert log.commands and np.allclose(log.commands[-1], 0.0)


def test_cli_exits_2_on_a_config_error_raised_at_run_start(tmp_path, capsys):
    code = main(["run", str(EXAMPLES / "calibrated_ibvs_f.toml"), "--set", "run.progress=false",
                 "--set", "estimator.desired_depths_m=[0.5, 0.5]"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("uvservo: error: ") and "desired_depths_m gives 2 depths" in err


# ---------------------------------------------------------------- issue 18, #16: a faulty plugin's output


class ShortControl(uvservo.ControlLaw):
    """A law whose command misses a joint, or whose constrain() breaks a good one."""

    Config = uvservo.make("control_laws", "proportional").Config
    where = "velocity"

    def velocity(self, s, s_desired, J, J_desired):
        return np.zeros(J.shape[1] - 1) if self.where == "velocity" else np.zeros(J.shape[1])

    def constrain(self, q, qdot, joint_limits, dt):
        return np.full(qdot.size, np.nan) if self.where == "constrain" else qdot


@pytest.mark.parametrize("where, returned", [
    ("velocity", "an array of shape (5,)"),
    ("constrain", "an array of shape (6,) with NaN at 6 of its 6 elements"),
])
def test_a_bad_command_is_the_control_laws_fault(where, returned):
    control = ShortControl()
    control.where = where
    pipe = make_pipeline(control=control)
    log = CommandLog(pipe.robot)
    rec = pipe.run(B)
    assert rec.status == "component_error"
    assert f"the control law ShortControl returned from {where}() {returned}" in rec.reason
    assert "expected a finite joint velocity of shape (6,)" in rec.reason
    assert all(c.shape == (6,) and np.all(np.isfinite(c)) for c in log.commands)
    assert np.allclose(log.commands[-1], 0.0)


class BadFeature(ImagePoints):
    """image-points returning NaN in two elements, or one element too few, from the loop's 3rd step."""

    mode = "nan"

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.calls, self.armed = 0, False

    def compute(self, initial, current, desired):
        s = super().compute(initial, current, desired)
        if self.armed:
            self.calls += 1
            if self.calls >= 3:
                if self.mode == "nan":
                    s = s.copy()
                    s[[2, 7]] = np.nan
                else:
                    s = s[:-1]
        return s


@pytest.mark.parametrize("mode, returned", [
    ("nan", "an array of shape (12,) with NaN at 2 of its 12 elements ([2, 7])"),
    ("short", "an array of shape (11,)"),
])
def test_a_bad_feature_vector_is_the_features_fault_and_says_what_it_was(mode, returned):
    feature = BadFeature()
    feature.mode = mode
    rec = _armed_in_the_loop(make_pipeline(feature=feature), feature).run(B)
    assert rec.status == "component_error"
    assert f"the projective feature BadFeature returned from compute() {returned}" in rec.reason
    assert "expected a finite feature vector of shape (12,)" in rec.reason
    assert "expected (12,), got (12,)" not in rec.reason


class ExitingEstimator(uvservo.load("jacobian_estimators", "broyden")):
    def jacobian(self, q):
        raise SystemExit("a plugin called sys.exit")


def test_system_exit_inside_a_component_is_a_component_error_with_a_record(tmp_path):
    pipe = make_pipeline(estimator=ExitingEstimator())
    log = CommandLog(pipe.robot)
    try:
        rec = pipe.run(B)
    except SystemExit:
        pytest.fail("SystemExit of a component ended the run without a record")
    assert rec.status == "component_error"
    assert "SystemExit: a plugin called sys.exit" in rec.reason
    assert "raised in the jacobian estimator ExitingEstimator.jacobian" in rec.reason
    assert "Traceback" in rec.traceback
    assert np.allclose(log.commands[-1], 0.0)
    rec.save(tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "component_error"
