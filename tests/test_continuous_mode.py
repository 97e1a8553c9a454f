"""run.mode: look-then-move (each command held for run.dt_s) or continuous (held for the measured frame period)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.servo.loop import PERIOD_BOUNDS
from uvservo.sim import simulate

from helpers import make_pipeline

SCENARIO = ScenarioConfig(translation_m=(0.05, 0.03, -0.04), rotation_deg=(0.0, 0.0, 10.0))
PinholeCamera = type(uvservo.make("camera", "pinhole"))
FreeCamera = type(uvservo.make("robot", "free-camera"))


class StampedCamera(PinholeCamera):
    """A pinhole camera at ``fps`` whose frame index advances by ``skip(k)`` frames at capture ``k``."""

    def __init__(self, fps=30.0, skip=lambda k: 1, *a, **k):
        super().__init__(*a, **k)
        self.fps, self.skip, self.frame, self.captures = fps, skip, 0, 0

    def capture(self):
        self.frame += self.skip(self.captures)
        self.captures += 1
        return dataclasses.replace(super().capture(), timestamp_s=self.frame / self.fps)


class PeriodRobot(FreeCamera):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.periods: list[float] = []

    def apply_velocity(self, qdot, dt):
        self.periods.append(dt)
        super().apply_velocity(qdot, dt)


def _run(camera, gain=6.0, **run):
    robot = PeriodRobot()
    run = {"max_iterations": 2000, **run}
    pipeline = make_pipeline(run=RunConfig(progress=False, **run), robot=robot, camera=camera,
                             control_params={"gain": gain, "beta": 0.5})
    return simulate(pipeline.servo(), SCENARIO), robot


def test_look_then_move_is_the_default_and_says_so():
    record, robot = _run(StampedCamera(), gain=0.2)
    assert RunConfig().mode == "look-then-move"
    assert record.timing.startswith("look-then-move") and record.summary()["timing"] == record.timing
    np.testing.assert_array_equal(record.t_s, np.arange(len(record.t_s)) * 1.0)
    assert set(robot.periods) <= {1.0, 0.0}


@pytest.mark.parametrize("seed", [0, 3])
def test_continuous_control_holds_each_command_for_the_measured_period_and_converges(seed):
    record, robot = _run(StampedCamera(), mode="continuous", dt_s=0.05, seed=seed)
    assert record.status == "converged", record.reason
    assert "measured period" in record.timing
    steps = np.diff(record.t_s)
    # between two loop views one frame (1/30 s) unless exploratory views were taken in between
    assert np.median(steps) == pytest.approx(1 / 30)
    loop_periods = [p for p in robot.periods[-len(record.qdot) + 1:] if p > 0]
    assert pytest.approx(1 / 30) in loop_periods and 0.05 not in loop_periods[1:]


def test_dropped_and_late_frames_give_longer_periods_within_bounds():
    late = lambda k: 10 if k % 7 == 0 else (2 if k % 2 else 1)  # noqa: E731
    record, robot = _run(StampedCamera(skip=late), mode="continuous", dt_s=1 / 30, max_iterations=60)
    periods = np.array([p for p in robot.periods if p > 0])
    low, high = PERIOD_BOUNDS[0] / 30, PERIOD_BOUNDS[1] / 30
    assert periods.min() >= low - 1e-12 and periods.max() <= high + 1e-12
    assert np.isclose(periods, 2 / 30).any() and np.isclose(periods, high).any()


class UnstampedCamera(PinholeCamera):
    """A pinhole camera whose observations carry no timestamp (a camera that gives none)."""

    def capture(self):
        return dataclasses.replace(super().capture(), timestamp_s=None)


def test_continuous_without_timestamps_falls_back_to_dt_and_says_so():
    record, robot = _run(UnstampedCamera(), mode="continuous", dt_s=1 / 30, max_iterations=30)
    assert "no timestamp" in record.timing
    np.testing.assert_allclose(record.t_s, np.arange(len(record.t_s)) / 30)
    assert {round(p, 12) for p in robot.periods if p > 0} == {round(1 / 30, 12)}


def test_the_gains_and_periods_are_described_in_seconds():
    fields = RunConfig.model_fields
    assert "1/s" in fields["dt_s"].description and "1/s" in fields["mode"].description
    assert "seconds" in fields["watchdog_s"].description and "rad" in fields["max_joint_step_rad"].description
