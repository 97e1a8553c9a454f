"""``uvservo plot`` on every run a user may have: ended at teaching, damaged, unreadable, misaligned."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from uvservo.cli import main

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "configs"
STEMS = {"run.png", "run.svg", "joint_velocities.png", "joint_velocities.svg"}


def _run(tmp_path: Path, name: str, *sets: str) -> Path:
    out = tmp_path / name
    argv = ["run", str(EXAMPLES / "trifocal_b.toml"), "--out", str(out), "--set", "run.progress=false",
            "--set", "robot.name='free-camera'"]
    for s in sets:
        argv += ["--set", s]
    assert main(argv) in (0, 1, 3)
    return out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    return _run(tmp_path_factory.mktemp("plot"), "short", "run.max_iterations=4")


@pytest.mark.parametrize(
    "status, sets",
    [
        ("lost_features", ["scenario.translation_m=[0, 0, 0.8]"]),
        ("degenerate_geometry", ["scenario.points_m=[[0,0,1],[0,0,1],[0,0,1],[0,0,1],[0,0,1],[0,0,1]]"]),
        ("unreachable", ["robot.name='puma560'", "scenario.translation_m=[0, 0, -3]"]),
    ],
    ids=["lost features", "degenerate geometry", "unreachable"],
)
def test_runs_that_ended_at_teaching_are_drawn(tmp_path, capsys, status, sets):
    out = _run(tmp_path, "run", *sets)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == status and summary["iterations"] == 0, summary["reason"]
    assert main(["plot", str(out)]) == 0, capsys.readouterr().err
    assert {p.name for p in (out / "figures").iterdir()} == STEMS


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for name in ("record.npz", "summary.json"):
        (dst / name).write_bytes((src / name).read_bytes())
    return dst


DAMAGE = {
    "truncated record": ("record.npz", lambda b: b[: len(b) // 2], "record.npz' is not a readable record"),
    "empty record": ("record.npz", lambda b: b"", "record.npz' is empty"),
    "record of garbage": ("record.npz", lambda b: os.urandom(300), "record.npz' is not a readable record"),
    "broken summary": ("summary.json", lambda b: b[: len(b) // 3], "summary.json' is not valid JSON"),
    "summary a list": ("summary.json", lambda b: b"[1, 2, 3]", "holds a JSON list; expected a JSON object"),
    "summary not UTF-8": ("summary.json", lambda b: b"\xff\xfe{}", "summary.json' is not UTF-8"),
    "config a string": ("summary.json", lambda b: b'{"config": "x"}', "'config' is a str; expected an object"),
    "focal length a string": ("summary.json", lambda b: b'{"config": {"camera": {"focal_length_px": "a"}}}',
                              "config.camera.focal_length_px' is 'a'; expected a finite number"),
}


@pytest.mark.parametrize("case", DAMAGE)
def test_a_damaged_run_directory_exits_2_naming_the_file_and_what_was_expected(tmp_path, capsys, short_run, case):
    name, damage, expected = DAMAGE[case]
    run = _copy(short_run, tmp_path / "run")
    (run / name).write_bytes(damage((run / name).read_bytes()))
    assert main(["plot", str(run)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("uvservo: error: ") and "Traceback" not in err
    assert expected in err and "uvservo run --out" in err or expected in err, err
    assert not (run / "figures").exists() or not list((run / "figures").iterdir())


def test_an_array_of_the_wrong_shape_is_named(tmp_path, capsys, short_run):
    run = _copy(short_run, tmp_path / "run")
    with np.load(run / "record.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["q"] = arrays["q"].ravel()
    np.savez(run / "record.npz", **arrays)
    assert main(["plot", str(run)]) == 2
    assert "'q' has shape" in capsys.readouterr().err


def test_unreadable_files_and_a_read_only_directory_exit_2(tmp_path, capsys, short_run, monkeypatch):
    run = _copy(short_run, tmp_path / "run")
    real_read = Path.read_bytes

    def denied(self):
        if self.name == "record.npz":
            raise PermissionError(13, "Permission denied")
        return real_read(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    assert main(["plot", str(run)]) == 2
    err = capsys.readouterr().err
    assert "record.npz' cannot be read (permission denied)" in err
    monkeypatch.setattr(Path, "read_bytes", real_read)
    # a directory that cannot take the figures (as root, chmod does not stop writes: a file stands in its way)
    (run / "figures").write_text("not a directory")
    assert main(["plot", str(run)]) == 2
    assert "figures' exists and is not a directory" in capsys.readouterr().err
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p).endswith("elsewhere") else real_access(p, mode))
    assert main(["plot", str(run), "--out", str(tmp_path / "elsewhere")]) == 2
    assert "elsewhere' is not writable" in capsys.readouterr().err


def test_a_record_whose_per_step_arrays_differ_in_length_is_drawn_with_a_warning_naming_them(tmp_path, capsys, short_run):
    run = _copy(short_run, tmp_path / "run")
    with np.load(run / "record.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["s"] = arrays["s"][:-2]
    arrays["qdot"] = arrays["qdot"][:-1]
    np.savez(run / "record.npz", **arrays)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["plot", str(run)]) == 0
    text = " ".join(str(w.message) for w in caught)
    assert "differ in length" in text and f"s {len(arrays['q']) - 2}" in text and "qdot" in text, text
    assert {p.name for p in (run / "figures").iterdir()} == STEMS


def test_figures_are_never_written_through_a_link(tmp_path, capsys, short_run):
    run = _copy(short_run, tmp_path / "run")
    victim = tmp_path / "victim.png"
    victim.write_text("keep me\n")
    (run / "figures").mkdir()
    (run / "figures" / "run.png").symlink_to(victim)
    assert main(["plot", str(run)]) == 4  # refused, as an output error naming the link
    assert "run.png is a symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "keep me\n"
