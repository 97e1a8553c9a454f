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
        (lambda tmp: (Path("/proc/uvservo-cannot-be-here"), None), "cannot write in /proc"),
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
    ("trifocal_f.toml", [], 1.5, [signal.SIGHUP]),  # a closed terminal
    ("trifocal_f.toml", [], 2.2, [signal.SIGHUP, signal.SIGHUP, signal.SIGTERM]),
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


def test_sighup_with_the_terminal_gone_still_writes_the_record(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "uvservo.cli", "run", str(CONFIGS / "trifocal_f.toml"), "--out", str(out)]
    for kv in ["run.progress=false", "run.settle_steps=100000", "run.max_iterations=100000"]:
        cmd += ["--set", kv]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert proc.stdout.readline().startswith("uvservo run")
    time.sleep(1.5)
    proc.stdout.close()  # the terminal is gone: every later print meets a closed pipe
    proc.send_signal(signal.SIGHUP)
    err = proc.stderr.read()
    proc.wait(timeout=60)
    assert proc.returncode == 1 and "Traceback" not in err, err
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    with np.load(out / "record.npz") as data:
        assert len({len(data[k]) for k in PER_STEP}) == 1


def test_a_ctrl_c_while_the_command_starts_prints_one_line(monkeypatch, capsys):
    import uvservo.cli as cli

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    assert cli.main(["list"]) == 1
    captured = capsys.readouterr()
    assert captured.err == "uvservo: interrupted while starting; nothing was written\n" and captured.out == ""


def test_importing_the_command_line_loads_only_its_exit_codes():
    code = "import sys, uvservo.cli; print(sorted(m for m in sys.modules if m.startswith('uvservo')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout
    assert out.strip() == "['uvservo', 'uvservo.cli', 'uvservo.exits']"
    code = "import sys, uvservo.exits; print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'pydantic')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60).stdout
    assert out.strip() == "[]", "uvservo.exits must load the standard library alone"


#: what the console script does, after saying it started
_CONSOLE = "import sys; sys.argv[0] = 'uvservo'; print('up', flush=True); from uvservo.cli import main; sys.exit(main())"


@pytest.mark.parametrize("delay_s", [0.04, 0.1, 0.25, 0.6])
def test_a_ctrl_c_during_the_imports_gives_one_line_and_no_traceback(tmp_path, delay_s):
    proc = subprocess.Popen([sys.executable, "-c", _CONSOLE, "run", str(CONFIGS / "trifocal_f.toml"), "--out",
                             str(tmp_path / "run"), "--set", "run.progress=false"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "up\n"
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert len(err.splitlines()) <= 1 and (not err or err.startswith("uvservo: interrupted")), err
    assert proc.returncode == 1, err
    if "nothing was written" in err:
        assert not (tmp_path / "run").exists()
    else:  # on a loaded machine the run may have started: its record is complete
        assert json.loads((tmp_path / "run" / "summary.json").read_text())["status"] == "interrupted"


_LATE = """
import os, signal, sys
import uvservo.cli as cli
say = cli._say
def late(text="", err=False):
    say(text, err)
    if text.startswith({when!r}):
        os.kill(os.getpid(), signal.SIGTERM)
cli._say = late
sys.argv = ["uvservo", "run", {config!r}, "--out", {out!r}, "--set", "run.progress=false"]
code = cli.main()
os.kill(os.getpid(), signal.SIGTERM)  # after the command returned, while the process exits
sys.exit(code)
"""


@pytest.mark.parametrize("when", ["uvservo run", "  pipeline", "  wrote"],
                         ids=["while starting", "after the run, while printing", "after writing"])
def test_a_signal_after_a_converged_run_was_written_keeps_its_exit_code(tmp_path, when):
    config = tmp_path / "c.toml"
    config.write_text((CONFIGS / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', 'name = "free-camera"'))
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", _LATE.format(when=when, config=str(config), out=str(out))],
                          capture_output=True, text=True, timeout=120)
    assert "Traceback" not in proc.stderr, proc.stderr
    if when == "uvservo run":  # before the pipeline is built: nothing ran, nothing is written
        assert proc.returncode == 1 and not out.exists(), proc.stderr
        assert proc.stderr == "uvservo: interrupted before the run started; nothing was written\n"
        return
    summary = json.loads((out / "summary.json").read_text())
    assert proc.returncode == 0 and summary["status"] == "converged", proc.stdout + proc.stderr
    assert "SIGTERM received after the run ended" in proc.stderr


def test_a_signal_during_the_final_write_is_reported_not_swallowed(tmp_path, monkeypatch, capsys):
    import uvservo.output

    commit = uvservo.output.OutputDir.commit

    def signalled(self):
        os.kill(os.getpid(), signal.SIGINT)
        return commit(self)

    monkeypatch.setattr(uvservo.output.OutputDir, "commit", signalled)
    config = tmp_path / "c.toml"
    config.write_text((CONFIGS / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', 'name = "free-camera"'))
    assert main(["run", str(config), "--out", str(tmp_path / "run"), "--set", "run.progress=false"]) == 0
    err = capsys.readouterr().err
    assert "SIGINT received after the run ended; its results were written whole first" in err
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["status"] == "converged"


def test_a_ctrl_c_while_the_robot_stops_keeps_the_record_and_never_says_nothing_was_written(tmp_path, monkeypatch, capsys):
    import uvservo

    robot = uvservo.load("robots", "free-camera")
    stop = robot.stop
    calls = []

    def counting(self):
        calls.append(1)
        return stop(self)

    config = tmp_path / "c.toml"
    config.write_text((CONFIGS / "ibvs_translation_b.toml").read_text().replace('name = "puma560"', 'name = "free-camera"'))
    argv = ["run", str(config), "--set", "run.progress=false"]
    monkeypatch.setattr(robot, "stop", counting)
    assert main(argv) == 0
    last = len(calls)

    def interrupted(self):  # the signal lands inside the last stop(), after every iteration ran
        calls.append(1)
        if len(calls) == 2 * last:
            raise KeyboardInterrupt
        return stop(self)

    monkeypatch.setattr(robot, "stop", interrupted)
    capsys.readouterr()
    code = main([*argv, "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert "before the run started" not in err and "nothing was written" not in err, err
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["iterations"] > 0 and code in (0, 1), (code, err)
    with np.load(tmp_path / "run" / "record.npz") as data:
        assert len({len(data[k]) for k in PER_STEP}) == 1
