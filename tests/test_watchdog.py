"""run.watchdog_s: a camera that repeats its last frame and timestamp stops the run as stale_frames."""

from __future__ import annotations

import dataclasses

import pytest

import uvservo
from uvservo import RunConfig, ScenarioConfig
from uvservo.servo.limits import StaleFramesError, Watchdog
from uvservo.sim import simulate

from helpers import CommandLog, make_pipeline

SCENARIO = ScenarioConfig(translation_m=(0.05, 0.03, -0.04), rotation_deg=(0.0, 0.0, 10.0))
PinholeCamera = type(uvservo.make("camera", "pinhole"))


class FreezingCamera(PinholeCamera):
    """A pinhole camera at 30 Hz whose frames freeze after ``freeze_after`` captures (the last one, repeated)."""

    def __init__(self, freeze_after: int | None, *a, **k):
        super().__init__(*a, **k)
        self.freeze_after, self.frames, self.last = freeze_after, 0, None

    def capture(self):
        if self.freeze_after is not None and self.frames >= self.freeze_after:
            return self.last
        self.last = dataclasses.replace(super().capture(), timestamp_s=self.frames / 30.0)
        self.frames += 1
        return self.last


def _run(freeze_after, freeze_at_step=None, **run):
    """A run whose camera freezes after ``freeze_after`` captures, or after the loop's step ``freeze_at_step``."""
    run = {"max_iterations": 300, **run}
    camera = FreezingCamera(freeze_after)

    def freeze(k, servo, world, record):
        if k == freeze_at_step:
            camera.freeze_after = camera.frames

    robot = uvservo.make("robots", "free-camera")
    _run.log = CommandLog(robot)
    pipeline = make_pipeline(run=RunConfig(progress=False, **run), camera=camera, robot=robot)
    return simulate(pipeline.servo(), SCENARIO, observers=[freeze])


@pytest.mark.parametrize("extra", [0, 5, 17])
def test_a_camera_that_freezes_in_the_loop_stops_the_run(extra):
    live = _run(None, watchdog_s=2.5)
    assert live.status == "converged", live.reason
    record = _run(None, freeze_at_step=extra, watchdog_s=2.5)
    assert record.status == "stale_frames", record.reason
    assert "run.watchdog_s = 2.5 s" in record.reason
    # commands of 1 s each (the loop's, or an exploration's at step 0): within three of them the run ends
    assert extra + 1 <= len(record.q) <= extra + 1 + 3
    assert not _run.log.commands[-1].any()  # the robot was stopped
    # the frozen frame was never used as a view: no step after the freeze
    assert len(record.q) == extra + 1


def test_without_a_watchdog_a_frozen_camera_is_not_noticed():
    record = _run(50, max_iterations=20)
    assert record.status != "stale_frames"


def test_a_camera_frozen_at_teaching_stops_teaching():
    record = _run(5, watchdog_s=0.5)
    assert record.status == "stale_frames" and record.reason.startswith("teaching:")


def test_the_wall_clock_counts_too_and_missing_timestamps_are_fresh():
    now = [0.0]
    dog = Watchdog(1.0, clock=lambda: now[0])
    dog.observe(0.0)
    now[0] = 0.9
    dog.observe(0.0)
    now[0] = 1.2
    with pytest.raises(StaleFramesError, match="no fresh frame for 1.2 s"):
        dog.observe(0.0)
    dog.observe(None)
    now[0] = 5.0
    dog.observe(None)  # no timestamp: cannot be judged, counted fresh
    dog.observe(1.0)
    dog.advance(0.6)
    dog.observe(1.0)
    dog.advance(0.6)
    with pytest.raises(StaleFramesError):
        dog.observe(1.0)
