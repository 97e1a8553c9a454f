"""The whole command line under random and damaged input: an exit code from the documented ones, never a
traceback, never a hang.

Random argv for run, describe, list and plot; random and damaged TOML configs and ``--set`` values; damaged
sweep files; ``plot`` on damaged run directories. Calls run in-process through ``main(argv)``, a sample in a
subprocess with a timeout. Every example is derandomized (the same inputs on every machine), every run is
bounded to a few iterations, and every output path lies in a temporary directory.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uvservo.cli import EXIT_CODES, main

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "examples" / "configs"
SWEEPS = ROOT / "examples" / "sweeps"
#: what keeps any run short and small, whatever the config says
BOUNDS = ["run.max_iterations=2", "run.progress=false", "run.noise_frames=2", "run.teach_frames=1",
          "run.exploration_frames=1", "camera.image_width_px=200", "camera.image_height_px=200"]
BOUNDED = [a for kv in BOUNDS for a in ("--set", kv)]
#: each in-process call, at most (a bounded run takes well under a second)
CALL_LIMIT_S = 30.0
SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

KEYS = ["control.gain", "control.beta", "control.lambda", "control.lamda", "run.dt_s", "run.seed", "run.tolerance_px",
        "run.max_iterations", "estimator.name", "feature.name", "feature.elements", "camera.noise_std_px",
        "camera.focal_length_px", "scenario.translation_m", "scenario.rotation_deg", "robot.name", "robot",
        "nothing.here", "", ".", "control..gain", "run"]
VALUES = ["0.3", "-1", "0", "nan", "inf", "-inf", "1e308", "5e-324", "true", "'x'", '"a\nb"', "a\nb", "[1, 2",
          "[0, 0, 0.1]", "{}", "{a = 1}", "[" * 64 + "]" * 64, "[" * 5000 + "]" * 5000, "\ufeff1", "\x00", "",
          "'broyden'", "'brodyen'", "[[1], 'a']", "99999999999999999999999"]


def _call(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    elapsed = time.perf_counter() - t0
    assert elapsed < CALL_LIMIT_S, (argv, elapsed)
    return code, out.getvalue(), err.getvalue()


def _check(argv: list[str], allowed=EXIT_CODES) -> int:
    code, out, err = _call(argv)
    assert isinstance(code, int) and code in allowed, (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code == 2 and err and not err.startswith("usage:"):
        assert "uvservo: error: " in err or "usage:" in err, (argv, err)
    return code


def _sets(draw) -> list[str]:
    pairs = draw(st.lists(st.tuples(st.sampled_from(KEYS) | st.text(max_size=12),
                                    st.sampled_from(VALUES) | st.text(max_size=12)), max_size=3))
    return [a for k, v in pairs for a in ("--set", f"{k}={v}")]


@st.composite
def run_argv(draw, tmp: Path) -> list[str]:
    config = draw(st.sampled_from(["trifocal_b.toml", "ibvs_translation_b.toml", "reference_kinematic.toml",
                                   "missing.toml", "", "DIR"]))
    path = str(CONFIGS / config) if config.endswith(".toml") else (str(tmp) if config == "DIR" else config)
    argv = ["run", path, *_sets(draw)]
    if draw(st.booleans()):
        argv += ["--out", str(tmp / draw(st.sampled_from(["a", "b", "a/b", "file"])))]
    if draw(st.booleans()):
        argv += ["--save-images", draw(st.sampled_from(["0", "1", "-3", "x", "2"]))]
    if draw(st.booleans()):
        argv.append("--overwrite")
    argv += draw(st.lists(st.sampled_from(["--bogus", "-x", "--out", "--set", "--save-images"]), max_size=1))
    return argv + BOUNDED


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("fuzz")
    (tmp / "file").write_text("a file where a directory is expected\n")
    return tmp


@given(data=st.data())
@settings(max_examples=30, **SETTINGS)
def test_random_argv_of_run_describe_list_and_plot(workdir, data):
    command = data.draw(st.sampled_from(["run", "describe", "list", "plot", "other"]))
    if command == "run":
        argv = data.draw(run_argv(workdir))
    elif command == "describe":
        argv = ["describe", *data.draw(st.lists(st.sampled_from(
            ["jacobian_estimators", "estimator", "robot", "robots", "run", "scenario", "least-squares", "brodyen",
             "proportional", "x", ""]) | st.text(max_size=8), max_size=3))]
    elif command == "list":
        argv = ["list", *data.draw(st.lists(st.sampled_from(["--help", "x", "--bogus"]), max_size=1))]
    elif command == "plot":
        argv = ["plot", data.draw(st.sampled_from([str(workdir), str(workdir / "file"), "missing", ""]))]
        if data.draw(st.booleans()):
            argv += ["--out", str(workdir / "figs")]
    else:
        argv = data.draw(st.lists(st.text(max_size=10), max_size=3))
    _check(argv)


def _damage(data, text: str) -> bytes:
    raw = text.encode()
    how = data.draw(st.sampled_from(["truncate", "flip", "insert", "bom", "nul", "delete line", "duplicate key"]))
    if how == "truncate":
        return raw[: data.draw(st.integers(0, len(raw)))]
    if how == "flip":
        i = data.draw(st.integers(0, len(raw) - 1))
        return raw[:i] + bytes([raw[i] ^ data.draw(st.integers(1, 255))]) + raw[i + 1:]
    if how == "insert":
        i = data.draw(st.integers(0, len(raw)))
        return raw[:i] + data.draw(st.binary(max_size=16)) + raw[i:]
    if how == "bom":
        return b"\xef\xbb\xbf" + raw
    if how == "nul":
        return raw.replace(b"=", b"=\x00", 1)
    lines = text.splitlines(keepends=True)
    i = data.draw(st.integers(0, max(0, len(lines) - 1)))
    if how == "delete line":
        return "".join(lines[:i] + lines[i + 1:]).encode()
    return "".join(lines[: i + 1] + [lines[i]] + lines[i + 1:]).encode()


@given(data=st.data())
@settings(max_examples=20, **SETTINGS)
def test_damaged_configs_and_set_values(tmp_path_factory, data):
    name = data.draw(st.sampled_from(["trifocal_b.toml", "ibvs_translation_b.toml", "reference_kinematic.toml"]))
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_bytes(_damage(data, (CONFIGS / name).read_text()))
    _check(["run", str(path), *_sets(data.draw), *BOUNDED])


@st.composite
def sweep_text(draw) -> str:
    text = (SWEEPS / "small.toml").read_text().replace('"../configs/', f'"{CONFIGS}/')
    # every trial a few iterations long
    text = text.replace('description = "trifocal features', 'set = ["run.max_iterations=2"]\ndescription = "trifocal')
    text = text.replace('set = ["estimator.name=broyden"]', 'set = ["estimator.name=broyden", "run.max_iterations=2"]')
    edits = draw(st.lists(st.sampled_from([
        ("count = 2", "count = 1"), ("count = 2", "count = -1"), ("count = 2", "count = 'two'"),
        ("roll_deg = [0, 90]", "roll_deg = [90, 0]"), ("roll_deg = [0, 90]", "roll_deg = 7"),
        ("[methods.reference]", "[methods.reference]\nconfig = 'missing.toml'"), ("seed = 0", "seed = nan"),
        ("[report]", "[report]\nbogus = 1"), ("[scenarios]", "[scenarios]\n[scenarios]"), ("base = ", "bass = "),
    ]), max_size=2))
    for old, new in edits:
        text = text.replace(old, new, 1)
    return text


@given(text=sweep_text(), cut=st.one_of(st.none(), st.integers(0, 600)))
@settings(max_examples=6, **SETTINGS)
def test_sweep_files(tmp_path_factory, text, cut):
    tmp = tmp_path_factory.mktemp("sweep")
    path = tmp / "s.toml"
    path.write_text(text if cut is None else text[:cut])
    _check(["sweep", str(path), "--out", str(tmp / "out"), "--limit", "1", "--no-figures"])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plot") / "run"
    argv = ["run", str(CONFIGS / "trifocal_b.toml"), "--out", str(out), "--set", "robot.name='free-camera'",
            "--set", "run.progress=false", "--set", "run.max_iterations=3"]
    assert _call(argv)[0] in (0, 1)
    return out


_JSON = st.recursive(st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
                     lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.sampled_from(
                         ["config", "camera", "status", "focal_length_px", "image_width_px", "control", "beta",
                          "feature", "name", "iterations", "x"]), kids, max_size=4), max_leaves=10)


@pytest.fixture
def quick_figures(monkeypatch):
    """Figures drawn as small PNGs only: the same artists, a fraction of the time (test_cli_plot.py saves both)."""
    import uvservo.plotting.files as files

    def save_png(fig, directory, stem, dpi=110):
        return [files.write_file(directory, f"{stem}.png", lambda f: fig.savefig(f, format="png", dpi=20))]

    monkeypatch.setattr(files, "save_figure", save_png)


@given(data=st.data())
@settings(max_examples=20, **SETTINGS)
def test_plot_on_damaged_run_directories(tmp_path_factory, run_dir, quick_figures, data):
    run = tmp_path_factory.mktemp("damaged") / "run"
    run.mkdir()
    npz, js = (run_dir / "record.npz").read_bytes(), (run_dir / "summary.json").read_bytes()
    what = data.draw(st.sampled_from(["truncate npz", "garbage npz", "no npz", "no summary", "garbage json",
                                      "random json", "arrays", "intact"]))
    if what == "truncate npz":
        npz = npz[: data.draw(st.integers(0, len(npz) - 1))]
    elif what == "garbage npz":
        npz = data.draw(st.binary(max_size=200))
    elif what == "garbage json":
        js = js[: data.draw(st.integers(0, len(js) - 1))] + data.draw(st.binary(max_size=8))
    elif what == "random json":
        js = json.dumps(data.draw(_JSON)).encode()
    if what != "no npz":
        (run / "record.npz").write_bytes(npz)
    if what != "no summary":
        (run / "summary.json").write_bytes(js)
    if what == "arrays":  # per-step arrays cut to random lengths, values made non-finite
        with np.load(run / "record.npz") as d:
            arrays = {k: d[k] for k in d.files}
        for key in data.draw(st.lists(st.sampled_from(sorted(arrays)), max_size=4)):
            a = arrays[key].astype(float)
            if a.ndim and len(a) and data.draw(st.booleans()):
                a = a[: data.draw(st.integers(0, len(a)))]
            elif a.size:
                a.flat[data.draw(st.integers(0, a.size - 1))] = data.draw(st.sampled_from([np.nan, np.inf, -1e300]))
            arrays[key] = a
        np.savez(run / "record.npz", **arrays)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = _check(["plot", str(run), "--out", str(run / "figs")], allowed=(0, 2))
    if what == "intact":
        assert code == 0


SUBPROCESS_CASES = {
    "bad command": ["bogus"],
    "run, a FIFO as config": ["run", "{fifo}"],
    "run, /dev/zero as config": ["run", "/dev/zero"],
    "run, nested 100000 deep": ["run", "{nested}"],
    "run, deep --set": ["run", str(CONFIGS / "trifocal_b.toml"), "--set", "control.gain=" + "[" * 100000],
    "run, bounded": ["run", str(CONFIGS / "trifocal_b.toml"), *BOUNDED, "--out", "{tmp}/run"],
}


def _bounded_memory():  # a loader that reads /dev/zero whole must fail, not take the machine's memory
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


@pytest.mark.parametrize("case", SUBPROCESS_CASES)
def test_a_sample_in_a_subprocess_never_hangs(tmp_path, case):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    nested = tmp_path / "nested.toml"
    nested.write_text("a = " + "[" * 100000 + "]" * 100000 + "\n")
    argv = [a.format(fifo=fifo, nested=nested, tmp=tmp_path) for a in SUBPROCESS_CASES[case]]
    try:
        proc = subprocess.run([sys.executable, "-m", "uvservo.cli", *argv], capture_output=True, text=True, timeout=20,
                              stdin=subprocess.DEVNULL, preexec_fn=_bounded_memory)
    except subprocess.TimeoutExpired:
        pytest.fail(f"uvservo {' '.join(argv)[:80]} did not finish in 20 s")
    assert proc.returncode in EXIT_CODES, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
