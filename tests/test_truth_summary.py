"""The record's JSON writer and the simulation's path length in the summary."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from uvservo.record import ServoRecord, json_dumps
from uvservo.sim import GroundTruth, RunRecord, path_length_m


def _pose(x: float, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def test_json_dumps_takes_numpy_values_and_writes_strict_json():
    value = {
        "a": np.array([[1.0, 2.5], [np.nan, np.inf]]),
        "b": (np.int64(3), np.float32(0.5), np.bool_(True)),
        "c": {"d": float("-inf"), "e": np.float64(1.25), "f": None, "g": "x"},
    }
    text = json_dumps(value)
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text)
    assert back == {"a": [[1.0, 2.5], [None, None]], "b": [3, 0.5, True], "c": {"d": None, "e": 1.25, "f": None, "g": "x"}}
    assert json_dumps([1, 2], indent=None) == "[1, 2]"


def test_json_dumps_names_what_it_cannot_write():
    with pytest.raises(TypeError, match="set"):
        json_dumps({"a": {1, 2}})


def test_json_dumps_keeps_every_float_digit():
    rng = np.random.default_rng(4)
    x = rng.normal(size=50)
    assert json.loads(json_dumps(x)) == x.tolist()
    assert json.loads(json_dumps({"v": x[0]}))["v"] == float(x[0])


@pytest.mark.parametrize("seed", [0, 1])
def test_path_length_in_the_summary(seed):
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(6, 3))
    record = RunRecord(truth=GroundTruth(T_world_cam=[_pose(*c) for c in centres]))
    expected = float(np.sum(np.linalg.norm(np.diff(centres, axis=0), axis=1)))
    summary = record.summary()
    assert summary["path_length_m"] == pytest.approx(expected, rel=1e-15)
    assert list(summary)[-1] == "config"  # the config stays last


def test_path_length_of_a_run_without_poses_is_zero():
    assert RunRecord().summary()["path_length_m"] == 0.0
    assert path_length_m([]) == 0.0
    assert path_length_m([_pose(1.0)]) == 0.0
    assert path_length_m([_pose(0.0), _pose(3.0, 4.0)]) == 5.0


def test_loop_summary_has_no_path_length():
    # the loop's record knows no pose: the length is the simulation's to add
    assert "path_length_m" not in ServoRecord().summary()


def test_save_writes_strict_json(tmp_path):
    record = ServoRecord(noise_px=float("nan"), settings={"tolerance_px": math.inf})
    record.save(tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert summary["image_noise_px"] is None and summary["settings"]["tolerance_px"] is None
