"""Teach once at the goal in one process, servo to it from the start in another (uvservo teach / uvservo servo).

The simulated PUMA 560 stands in for an arm: a person jogs it to the goal
(here ``--set robot.q_start_rad`` at the joints the simulation's IK found),
``teach`` records there; a second process stands it at the start and
``servo`` runs. The loop reaches the simulated robot and camera only through
the Robot and Camera interfaces.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uvservo.config import load_config
from uvservo.errors import ConfigError
from uvservo.hardware_commands import add_commands, terminal_confirm
from uvservo.pipeline import Pipeline
from uvservo.teaching import FORMAT, VERSION, TeachingMismatchError, load_teaching

ROOT = Path(__file__).resolve().parents[1]
CONFIG = str(ROOT / "examples" / "configs" / "trifocal_b.toml")
DRIVER = """
import argparse, sys
from uvservo.hardware_commands import add_commands
parser = argparse.ArgumentParser(prog="uvservo")
add_commands(parser.add_subparsers(dest="command", required=True))
args = parser.parse_args(sys.argv[1:])
from uvservo.errors import ConfigError, RegistryError
try:
    code = args.func(args, None)
except (ConfigError, RegistryError) as err:  # as uvservo.cli reports them
    print(f"uvservo: error: {err}", file=sys.stderr)
    code = 2
sys.exit(code)
"""


def _command(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", DRIVER, *argv], capture_output=True, text=True, timeout=300)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="uvservo")
    add_commands(parser.add_subparsers(dest="command", required=True))
    return parser


@pytest.fixture(scope="module")
def reference():
    """``uvservo run``'s record of the same config (its q_desired is where a person would jog the arm)."""
    config = load_config(CONFIG, ["run.progress=false"])
    return Pipeline.from_config(config).run(config.scenario)


@pytest.fixture(scope="module")
def taught(tmp_path_factory, reference):
    out = tmp_path_factory.mktemp("teach") / "teaching"
    q_goal = [float(v) for v in reference.q_desired]
    done = _command("teach", CONFIG, "--out", str(out), "--set", f"robot.q_start_rad={q_goal}", "--set", "run.progress=false")
    assert done.returncode == 0, done.stdout + done.stderr
    return out


def test_the_parser_takes_teach_and_servo():
    args = _parser().parse_args(["servo", "c.toml", "--teaching", "T", "--out", "R", "--set", "a=1", "--confirm"])
    assert args.teaching == "T" and args.out == "R" and args.set == ["a=1"] and args.confirm and not args.overwrite
    with pytest.raises(SystemExit):
        _parser().parse_args(["servo", "c.toml", "--out", "R"])  # --teaching is required


def test_the_teaching_file_is_versioned_and_holds_the_goal(taught, reference):
    manifest = json.loads((taught / "teaching.json").read_text())
    assert manifest["format"] == FORMAT and manifest["version"] == VERSION
    assert manifest["config"]["feature"]["name"] == "trifocal" and len(manifest["taught_hash"]) == 64
    assert "q_start_rad" not in manifest["taught"]["robot"]
    loaded = load_teaching(taught)
    np.testing.assert_allclose(loaded.recording.q_desired, reference.q_desired, atol=1e-12)
    np.testing.assert_allclose(loaded.recording.points_desired, reference.points_desired, atol=1e-9)
    assert loaded.recording.sample_q.shape[1] == 6 and len(loaded.recording.auxiliary) == 6


def test_servo_from_the_start_in_another_process_converges_as_run_does(taught, reference, tmp_path):
    run = tmp_path / "run"
    done = _command("servo", CONFIG, "--teaching", str(taught), "--out", str(run), "--set", "run.progress=false")
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == reference.status == "converged"
    assert summary["iterations"] == reference.iterations
    assert summary["final_feature_error"] == pytest.approx(reference.final_feature_error, rel=1e-9)
    with np.load(run / "record.npz") as npz:
        np.testing.assert_allclose(npz["q"][0], reference.q_start, atol=1e-12)
    from uvservo.plotting import plot_run

    assert plot_run(run, tmp_path / "figures")


def test_a_changed_config_is_refused_naming_what_differs(taught, tmp_path):
    done = _command("servo", CONFIG, "--teaching", str(taught), "--out", str(tmp_path / "r"),
                    "--set", "camera.focal_length_px=700", "--set", "run.progress=false")
    assert done.returncode == 2 and not (tmp_path / "r").exists()
    assert "camera.focal_length_px: taught with 800.0, the config has 700.0" in done.stderr
    config = load_config(CONFIG, ["feature.name=epipolar"])
    with Pipeline.from_config(config) as pipeline:
        with pytest.raises(TeachingMismatchError, match="feature.name: taught with 'trifocal'"):
            load_teaching(taught, pipeline.resolved_config())


def test_the_loop_settings_may_change_between_runs_of_one_teaching(taught):
    config = load_config(CONFIG, ["control.gain=0.3", "run.max_iterations=10", "robot.q_start_rad=[0, 0.8, -3.2, 0, -1, 0]"])
    with Pipeline.from_config(config) as pipeline:
        load_teaching(taught, pipeline.resolved_config())  # no error


def test_a_teaching_of_another_version_or_format_is_refused(taught, tmp_path):
    import shutil

    copy = tmp_path / "t"
    shutil.copytree(taught, copy)
    manifest = json.loads((copy / "teaching.json").read_text())
    (copy / "teaching.json").write_text(json.dumps({**manifest, "version": VERSION + 1}))
    with pytest.raises(ConfigError, match=f"format version {VERSION + 1}"):
        load_teaching(copy)
    (copy / "teaching.json").write_text(json.dumps({**manifest, "format": "other"}))
    with pytest.raises(ConfigError, match="not a uvservo teaching"):
        load_teaching(copy)
    with pytest.raises(ConfigError, match="no teaching.json"):
        load_teaching(tmp_path / "nothing")


def test_confirm_without_a_terminal_refuses_and_teach_ends_declined(tmp_path, reference):
    import io

    assert terminal_confirm("move", stdin=io.StringIO("y\n"), stderr=io.StringIO()) is False  # not a terminal
    q_goal = [float(v) for v in reference.q_desired]
    done = subprocess.run([sys.executable, "-c", DRIVER, "teach", CONFIG, "--out", str(tmp_path / "t"), "--confirm",
                           "--set", f"robot.q_start_rad={q_goal}", "--set", "run.progress=false"],
                          capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=300)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "declined" in done.stdout and "refused" in done.stderr
    assert not (tmp_path / "t").exists()


def test_teach_and_servo_stand_a_tag_target_as_run_does(tmp_path):
    """A tag box (its corners as points) before the pinhole camera: taught in one process, servoed in another."""
    tags = ["scenario.target='tag-box'", "scenario.target_turn_deg=[45, 35, 0]", "run.progress=false"]
    config = load_config(CONFIG, tags)
    run = Pipeline.from_config(config).run(config.scenario)
    assert run.status == "converged"
    q_goal = [float(v) for v in run.q_desired]
    sets = [a for item in tags for a in ("--set", item)]
    done = _command("teach", CONFIG, "--out", str(tmp_path / "t"), *sets, "--set", f"robot.q_start_rad={q_goal}")
    assert done.returncode == 0, done.stdout + done.stderr
    done = _command("servo", CONFIG, "--teaching", str(tmp_path / "t"), "--out", str(tmp_path / "run"), *sets)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["status"] == "converged" and summary["iterations"] == run.iterations


def test_an_eye_to_hand_scenario_is_refused_by_teach_naming_the_mount(tmp_path):
    done = _command("teach", CONFIG, "--out", str(tmp_path / "t"), "--set", "scenario.mount='eye-to-hand'",
                    "--set", "scenario.target='tag-box'", "--set", "run.progress=false")
    assert done.returncode == 2 and "scenario.mount = 'eye-to-hand'" in done.stderr, done.stderr


def test_the_latency_measured_at_the_goal_is_kept_in_the_teaching_and_used_by_servo(tmp_path, reference):
    """A camera 2 frames late: teach measures it, teaching.json keeps it, and a later servo run uses it."""
    out, run = tmp_path / "teaching", tmp_path / "run"
    q_goal = [float(v) for v in reference.q_desired]
    late = ["--set", "camera.latency_frames=2", "--set", "run.progress=false", "--set", "run.seed=3"]
    done = _command("teach", CONFIG, "--out", str(out), "--set", f"robot.q_start_rad={q_goal}", *late)
    assert done.returncode == 0, done.stdout + done.stderr
    timing = json.loads((out / "teaching.json").read_text())["timing"]
    assert timing is not None and timing["latency_frames"] == 2 and timing["frame_period_s"] > 0, timing
    assert load_teaching(out).recording.timing == timing
    done = _command("servo", CONFIG, "--teaching", str(out), "--out", str(run), *late, "--set", "run.max_iterations=2")
    assert done.returncode in (0, 1), done.stdout + done.stderr
    summary = json.loads((run / "summary.json").read_text())
    assert summary["settings"]["latency_frames"] == 2, summary["timing"]
    assert summary["settings"]["frame_period_s"] == timing["frame_period_s"]
