"""Ground truth after the fact: the loop's record has no place for it, and a component that reaches for it fails.

The loop writes a :class:`ServoRecord`; the simulation keeps the true poses
in its own :class:`GroundTruth` and merges them into the
:class:`RunRecord` once the loop has returned.
"""

from __future__ import annotations

import dataclasses
import inspect
import sys

import numpy as np
import pytest

import uvservo
from uvservo import ScenarioConfig, Servo
from uvservo.record import ServoRecord
from uvservo.sim import GroundTruth, RunRecord

from helpers import make_pipeline

B = ScenarioConfig(translation_m=(0.054, 0.054, -0.054))
ImagePoints = uvservo.load("projective_features", "image-points")


def test_the_loops_record_has_no_place_for_truth():
    record = ServoRecord()
    assert "truth" not in {f.name for f in dataclasses.fields(ServoRecord)}
    assert not hasattr(record, "truth") and not hasattr(record, "__dict__")
    for name in ("truth", "T_world_cam", "target_world"):
        with pytest.raises(AttributeError):
            setattr(record, name, GroundTruth())


def test_the_loop_takes_no_record_from_its_caller():
    # a caller cannot hand the loop a record that carries truth: the loop makes its own
    assert list(inspect.signature(Servo.run).parameters) == ["self", "teaching", "on_step"]


class ReachingFeature(ImagePoints):
    """image-points that, a few steps into the loop, looks up its caller's record and reads the truth from it."""

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.seen: list[type] = []

    def compute(self, initial, current, desired):
        caller = sys._getframe(1).f_locals
        record = caller.get("record")
        if isinstance(record, ServoRecord):
            self.seen.append(type(record))
            if len(self.seen) == 3:
                return record.truth.T_world_cam[-1]  # what a feature cheating on the boundary would do
        return super().compute(initial, current, desired)


def test_a_component_reaching_for_the_truth_from_inside_the_loop_fails():
    feature = ReachingFeature()
    rec = make_pipeline(feature=feature).run(B)
    assert set(feature.seen) == {ServoRecord}  # the record the loop holds is never the simulation's
    assert rec.status == "component_error"
    assert "AttributeError: 'ServoRecord' object has no attribute 'truth'" in rec.reason
    assert "raised in the projective feature ReachingFeature.compute" in rec.reason
    # the truth was kept beside the loop all along, and merged afterwards
    assert isinstance(rec, RunRecord) and len(rec.truth.T_world_cam) == len(rec.q) > 0


@pytest.mark.parametrize("translation", [(0.054, 0.054, -0.054), (0.0, 0.03, 0.05)])
def test_the_truth_merged_afterwards_is_the_pose_of_every_capture(translation):
    seen: list[type] = []
    poses: list[np.ndarray] = []

    def observer(k, servo, world, record):
        seen.append(type(record))
        poses.append(world.camera_pose().copy())

    pipe = make_pipeline()
    rec = pipe.run(ScenarioConfig(translation_m=translation), observers=[observer])
    assert rec.status == "converged", rec.reason
    assert set(seen) == {ServoRecord}  # observers see the loop's record so far
    assert len(rec.T_world_cam) == len(rec.q) == len(poses)
    np.testing.assert_allclose(np.asarray(rec.T_world_cam), np.asarray(poses), atol=1e-12)
    assert rec.summary()["final_position_error_m"] < 1e-3
    assert rec.config == pipe.resolved_config(ScenarioConfig(translation_m=translation))


def test_merge_shares_the_loops_lists_and_keeps_its_config_unless_told():
    loop = ServoRecord(config={"run": {}}, iterations=2, status="converged")
    loop.q.extend([np.zeros(6), np.ones(6)])
    truth = GroundTruth(T_world_cam=[np.eye(4), np.eye(4)])
    merged = RunRecord.merge(loop, truth)
    assert merged.q is loop.q and merged.truth is truth and merged.config == {"run": {}}
    assert (merged.status, merged.iterations) == ("converged", 2)
    assert RunRecord.merge(loop, truth, {"x": 1}).config == {"x": 1}
