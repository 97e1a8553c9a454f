"""A component that raises an ordinary exception ends the run as component_error, record kept, exit 3."""

import json
import logging
from pathlib import Path

import numpy as np
import pytest

import uvservo
from uvservo import ScenarioConfig
from uvservo.cli import main
from uvservo.registry import default_registry

from helpers import CommandLog, make_pipeline

B = ScenarioConfig(translation_m=(0.054, 0.054, -0.054))
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "configs"
ImagePoints = uvservo.load("projective_features", "image-points")


class BuggyFeature(ImagePoints):
    """image-points with a bug that shows a few steps into the loop."""

    def __init__(self, config=None, **params):
        super().__init__(config, **params)
        self.steps = 0

    def start(self, initial, desired, auxiliary=()):
        self.steps = 0
        return super().start(initial, desired, auxiliary)

    def compute(self, initial, current, desired):
        self.steps += 1
        # teaching's exploratory motions compute the feature 13 times, the loop's first exploration 13 more
        if self.steps == 35:
            return {}["no such key"]  # an ordinary KeyError, as a plugin's bug would raise
        return super().compute(initial, current, desired)


def test_a_component_bug_stops_the_robot_and_keeps_the_record(caplog, tmp_path):
    pipe = make_pipeline(feature=BuggyFeature())
    log = CommandLog(pipe.robot)
    with caplog.at_level(logging.ERROR, logger="uvservo.servo"):
        rec = pipe.run(B)
    assert rec.status == "component_error"
    assert "KeyError" in rec.reason and "no such key" in rec.reason
    logged = [r for r in caplog.records if r.name == "uvservo.servo" and r.exc_info]
    assert logged and logged[0].exc_info[0] is KeyError
    assert "Traceback" in rec.traceback and "in compute" in rec.traceback
    assert 0 < rec.iterations < 10
    assert np.allclose(log.commands[-1], 0.0)
    rec.save(tmp_path)
    data = np.load(tmp_path / "record.npz")
    assert data["q"].shape[0] == data["s"].shape[0] == data["qdot"].shape[0] == len(rec.q)
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "component_error"


def test_a_bug_while_teaching_is_a_component_error_too():
    class BrokenStart(ImagePoints):
        def start(self, initial, desired, auxiliary=()):
            raise RuntimeError("bad frame")

    rec = make_pipeline(feature=BrokenStart()).run(B)
    assert rec.status == "component_error"
    assert rec.reason == "teaching: RuntimeError: bad frame (raised in the projective feature BrokenStart.start)"
    assert rec.iterations == 0


@pytest.fixture
def registered_buggy_feature():
    reg = default_registry()
    reg.register("projective_features", "buggy-test-feature", BuggyFeature)
    yield "buggy-test-feature"
    reg._extra["projective_features"].pop("buggy-test-feature", None)
    reg._classes.pop(("projective_features", "buggy-test-feature"), None)


def test_cli_exits_3_and_writes_the_traceback(tmp_path, capsys, registered_buggy_feature):
    text = (EXAMPLES / "ibvs_translation_b.toml").read_text()
    config = tmp_path / "config.toml"
    config.write_text(text.replace('name = "image-points"', f'name = "{registered_buggy_feature}"'))
    assert registered_buggy_feature in config.read_text()
    out = tmp_path / "out"
    code = main(["run", str(config), "--out", str(out), "--set", "run.progress=false"])
    captured = capsys.readouterr()
    assert code == 3
    assert "component_error" in captured.out
    assert "Traceback" in captured.err and "KeyError" in captured.err
    assert "KeyError" in (out / "log.txt").read_text()
    assert json.loads((out / "summary.json").read_text())["status"] == "component_error"


def test_from_config_keeps_the_scenario():
    config = uvservo.load_config(EXAMPLES / "trifocal_c.toml", ["run.progress=false"])
    pipe = uvservo.Pipeline.from_config(config)
    rec = pipe.run()
    assert rec.status == "converged"
    assert rec.config["scenario"] == config.scenario.model_dump(mode="json")
    # the goal is the scenario's (C: along the optical axis), not the zero motion
    assert np.linalg.norm(rec.T_world_cam[0][:3, 3] - rec.T_world_cam_desired[:3, 3]) > 0.1
