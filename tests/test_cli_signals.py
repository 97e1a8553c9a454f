"""The command line under any input and any signal: exit codes a script can trust, records never lost."""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from uvservo.cli import main

from helpers import make_pipeline
from test_config_fuzz import documents, to_toml

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "examples" / "configs"
PER_STEP = ("t_s", "q", "s", "s_goal", "error", "points", "inliers", "qdot", "step_time_s", "path_t")
# what keeps a fuzzed run short and small, whatever the document says
BOUNDS = ["run.max_iterations=2", "run.progress=false", "run.noise_frames=2", "run.teach_frames=1",
          "run.exploration_frames=1", "camera.image_width_px=200", "camera.image_height_px=200"]


@given(doc=documents())
@settings(derandomize=True, max_examples=40, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
def test_any_document_gives_an_exit_code_and_never_a_traceback(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("cli") / "c.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = main(["run", str(path), *[a for kv in BOUNDS for a in ("--set", kv)]])
    assert code in (0, 1, 2, 3)
    if code == 2:
        assert err.getvalue().startswith("uvservo: error: ") and "Traceback" not in err.getvalue()


@pytest.mark.parametrize(
    "make_out, expected",
    [
        (lambda tmp: (tmp / "f.txt", (tmp / "f.txt").write_text("x")), "exists and is not a directory"),
        (lambda tmp: (tmp / "f.txt" / "run", (tmp / "f.txt").write_text("x")), "is a file, not a directory"),
        (lambda tmp: (Path("/proc/uvservo-cannot-be-here"), None), "cannot create the directory"),
    ],
    ids=["a file", "under a file", "unwritable"],
)
def test_a_bad_out_is_refused_before_anything_runs(tmp_path, capsys, make_out, expected):
    out, _ = make_out(tmp_path)
    t0 = time.perf_counter()
    code = main(["run", str(CONFIGS / "trifocal_f.toml"), "--out", str(out)])
    assert code == 2 and expected in capsys.readouterr().err
    assert time.perf_counter() - t0 < 1.0  # refused before teaching


def test_ctrl_c_inside_the_feature_computation_keeps_every_array_aligned(tmp_path):
    import uvservo

    ImagePoints = uvservo.load("projective_features", "image-points")

    class Interrupting(ImagePoints):
        calls = 0

        def compute(self, initial, current, desired):
            Interrupting.calls += 1
            if Interrupting.calls == 40:
                raise KeyboardInterrupt
            return super().compute(initial, current, desired)

    rec = make_pipeline(feature=Interrupting()).run(uvservo.ScenarioConfig(translation_m=(0.054, 0.054, -0.054)))
    assert rec.status == "interrupted"
    rec.save(tmp_path)
    data = np.load(tmp_path / "record.npz")
    lengths = {key: len(data[key]) for key in PER_STEP}
    assert len(set(lengths.values())) == 1 and lengths["q"] > 0, lengths
    assert np.isnan(data["s"][-1]).all()  # the step the signal cut short has no features


def _run_and_signal(config, overrides, out, delay_s, signals):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "uvservo.cli", "run", str(config), "--out", str(out)]
    for kv in ["run.progress=false", "run.settle_steps=100000", "run.max_iterations=100000", *overrides]:
        cmd += ["--set", kv]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    first = proc.stdout.readline()  # printed before the run starts
    assert first.startswith("uvservo run"), first + proc.stderr.read()
    time.sleep(delay_s)
    for k, sig in enumerate(signals):
        proc.send_signal(sig)
        time.sleep(0.02 * k)
    rest, err = proc.communicate(timeout=60)
    return proc.returncode, first + rest, err


CASES = [  # (config, overrides, delay, signals): seeded moments, SIGINT and SIGTERM, a second signal while saving
    ("trifocal_f.toml", [], 1.2, [signal.SIGINT]),
    ("trifocal_f.toml", [], 2.0, [signal.SIGTERM]),
    ("trifocal_f.toml", [], 2.5, [signal.SIGTERM, signal.SIGINT]),
    ("reference_kinematic.toml", ["camera.noise_std_px=0.5"], 1.5, [signal.SIGINT, signal.SIGINT]),
    ("reference.toml", ["camera.image_width_px=400", "camera.image_height_px=400", "camera.focal_length_px=320"], 2.5,
     [signal.SIGTERM]),
    ("reference.toml", ["camera.image_width_px=400", "camera.image_height_px=400", "camera.focal_length_px=320"], 3.5,
     [signal.SIGINT, signal.SIGTERM]),
]


@pytest.mark.parametrize("config, overrides, delay, signals", CASES, ids=[f"{c[0]}-{c[2]}s-{len(c[3])}" for c in CASES])
def test_a_signal_at_any_moment_leaves_a_complete_record(tmp_path, config, overrides, delay, signals):
    out = tmp_path / "run"
    code, stdout, stderr = _run_and_signal(CONFIGS / config, overrides, out, delay, signals)
    assert "Traceback" not in stderr, stderr
    assert code == 1, stdout + stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    data = np.load(out / "record.npz")
    lengths = {key: len(data[key]) for key in PER_STEP}
    assert len(set(lengths.values())) == 1, lengths
    assert not list(out.glob(".*.tmp"))  # no half-written file left behind
